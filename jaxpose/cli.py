"""The ``jaxpose`` command line (DESIGN.md, "Contracts").

``jaxpose demo`` runs every system that has landed on its built-in scene and prints one summary
table. Each system gets its own subcommand when it lands (``pose``, ``track``, ``multiview``,
``assembly``, ``synth``); ``jaxpose data status`` / ``jaxpose data fetch`` check and fill the data
root (:mod:`jaxpose.data`). Bad input never produces a traceback: ``ValueError``,
``FileNotFoundError`` and friends become one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

from jaxpose import __version__
from jaxpose.data import DEFAULT_MIRROR, FetchError, load_catalogue

EXIT_BAD_INPUT = 2


@dataclass(frozen=True)
class System:
    """One of the four re-implemented systems and where it stands.

    ``scene``, for a system that has landed, runs it on its built-in scene and returns a one-line
    result for ``jaxpose demo``; ``None`` for a planned one.
    """

    command: str
    paper: str
    title: str
    status: str
    scene: Callable[[], str] | None = None


def _assembly_scene() -> str:
    """Paper 003 on its built-in scene: train on two test-world videos (``--demo``'s), parse the
    third at its keyframes in RGB and score it against its ground truth (sec. 6.1)."""
    import tempfile
    from pathlib import Path

    import jax

    from jaxpose.eval.assembly_metrics import annotated_states, video_metrics
    from jaxpose.io.block_video import read_block_video
    from jaxpose.methods import assembly as parser

    with tempfile.TemporaryDirectory(prefix="jaxpose-demo-") as scratch:
        train, test = _assembly_demo_folders(Path(scratch))
        model = parser.AssemblyModel.train(train, jax.random.key(0), settings=parser.QUICK_SETTINGS)
        folder = read_block_video(test)
        result = parser.parse_video(model, folder, frames="keyframes")
        truth = annotated_states(folder, result.frames)
    figures = video_metrics(result.states, truth)
    return (f"{len(truth)} keyframes of a tower build: state acc {figures['state_acc']:.0%}, "
            f"edge prec {figures['edge_prec']:.0%}")  # fmt: skip


SYSTEMS: tuple[System, ...] = (
    System("pose", "000", "single-image 3D pose by hierarchical GMM search", "planned"),
    System("track", "001", "3D tracking with adaptive colour-histogram appearance", "planned"),
    System("multiview", "002", "multi-view 3D pose and body shape from visual hulls", "planned"),
    System(
        "assembly",
        "003",
        "block-assembly RGB-D video to state graphs",
        "available: jaxpose assembly",
        _assembly_scene,
    ),  # fmt: skip
)


def format_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """Plain-text table with aligned columns."""
    cells = [list(map(str, header))] + [list(map(str, r)) for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(header))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(line.rstrip() for line in lines)


def _demo(args: argparse.Namespace) -> int:
    rows = []
    for system in SYSTEMS:
        result = "-"
        if system.scene is not None:
            print(f"running {system.command} on its built-in scene ...", file=sys.stderr)
            result = system.scene()
        rows.append((system.command, system.paper, system.title, system.status, result))
    print(f"jaxpose {__version__}: systems on their built-in scenes")
    print(format_table(("system", "paper", "what it estimates", "status", "built-in scene"), rows))
    return 0


@contextmanager
def _progress_bar(
    desc: str, unit: str, quiet: bool, unit_scale: bool = False
) -> Iterator[Callable[[int, int], None]]:
    """A ``progress(done, total)`` callback drawing a tqdm bar, created on the first call so that
    bad input (rejected before any work) never prints a bar."""
    from tqdm import tqdm

    bars: list[tqdm] = []

    def progress(done: int, total: int) -> None:
        if not bars:
            bars.append(
                tqdm(total=total, unit=unit, unit_scale=unit_scale, desc=desc, disable=quiet)
            )
        bars[0].update(done - bars[0].n)

    try:
        yield progress
    finally:
        for bar in bars:
            bar.close()


def _synth_blocks(args: argparse.Namespace) -> int:
    from jaxpose.synth import blocks

    with _progress_bar("synth blocks", "video", args.quiet) as progress:
        out = blocks.write_block_videos(
            args.out, args.kind, args.videos, args.seed, progress=progress
        )
    print(f"wrote {out}")
    return 0


def _assembly_demo_folders(root) -> tuple[list, object]:
    """Two training videos and one test video from the test world (short holds)."""
    from jaxpose.synth import block_scripts as scripts
    from jaxpose.synth import blocks

    config = scripts.VideoConfig(hold_frames=(4, 4), reach_frames=1)
    train = [blocks.save_video(blocks.build_video(t, "controlled", s, config=config),
                               root / f"train_{i}")
             for i, (t, s) in enumerate((("tower", 1), ("pyramid", 2)))]  # fmt: skip
    test = blocks.save_video(blocks.build_video("tower", "controlled", 3, config=config),
                             root / "test")  # fmt: skip
    return train, test


def _assembly(args: argparse.Namespace) -> int:
    import tempfile
    from pathlib import Path

    import jax

    from jaxpose.methods import assembly as parser

    if args.json is not None and Path(args.json).is_dir():
        raise ValueError(f"--json: {args.json} is a folder, expected a file path")
    frames = None if args.frames == "all" else args.frames
    with tempfile.TemporaryDirectory(prefix="jaxpose-assembly-") as scratch:
        if args.demo:
            train, video = _assembly_demo_folders(Path(scratch))
            model = parser.AssemblyModel.train(train, jax.random.key(args.seed),
                                               settings=parser.QUICK_SETTINGS)  # fmt: skip
        else:
            if args.video_dir is None or not args.train:
                raise ValueError("VIDEO_DIR and --train DIR... are required (or use --demo)")
            video, model = args.video_dir, list(args.train)
        summary = parser.parse_video_folder(
            video, model, modality=args.modality, prune=args.prune, frames=frames,
            out_dir=args.out, key=jax.random.key(args.seed),
        )  # fmt: skip
    rows = [(str(run["first_frame"]), str(run["last_frame"]), str(len(run["edges"])),
             ", ".join(f"{e['a_name']}-{e['b_name']}" for e in run["edges"]) or "empty")
            for run in summary["sequence"]]  # fmt: skip
    print(f"decoded {summary['video']}: {len(summary['sequence'])} state runs, "
          f"{summary['n_states']} states, visited {summary['visited_fraction']:.1%}")  # fmt: skip
    print(format_table(("from", "to", "edges", "blocks joined"), rows))
    if args.json is not None:
        from jaxpose._atomic import write_json_atomic

        write_json_atomic(args.json, summary, indent=1, allow_nan=False)
    return 0


def _synth_people(args: argparse.Namespace) -> int:
    from pathlib import Path

    from jaxpose.body.mocap import CLIPS
    from jaxpose.synth import people

    clip = args.clip
    if not Path(clip).exists():
        named = [info for info in CLIPS if info.name == clip]
        if not named:
            raise FileNotFoundError(f"--clip: {clip} is neither a file nor a catalogued trial")
        clip = named[0].path
    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size: expected WxH such as 640x480, got {args.size!r}") from None
    options = people.SceneOptions(
        views=args.views, image_size=(height, width), sex=args.sex, backpack=args.backpack
    )
    with _progress_bar("synth people", "image", args.quiet) as progress:
        out = people.write_people_scene(
            args.out, clip, args.frames, seed=args.seed, options=options, progress=progress
        )
    print(f"wrote {out}")
    return 0


def _data_status(args: argparse.Namespace) -> int:
    from pathlib import Path

    from jaxpose.data import FileState, check_files, data_root, default_data_root

    if args.root is not None:
        root = Path(args.root)
    else:
        try:
            root = data_root()
        except FileNotFoundError:
            root = default_data_root()
    statuses = check_files(load_catalogue().select(args.only), root)
    for status in statuses:
        print(f"{status.state.value:<17}  {status.path}")
    counts = {state: sum(s.state is state for s in statuses) for state in FileState}
    complete = counts[FileState.PRESENT] == len(statuses)
    print(f"{root}: {counts[FileState.PRESENT]} of {len(statuses)} files present, "
          f"{counts[FileState.MISSING]} missing, {counts[FileState.MISMATCH]} checksum mismatch"
          + ("" if complete else "; run `jaxpose data fetch`"))  # fmt: skip
    return 0 if complete else 1


def _data_fetch(args: argparse.Namespace) -> int:
    from pathlib import Path

    from jaxpose.data import default_data_root, fetch_files

    catalogue = load_catalogue()
    files = catalogue.select(args.only)
    dest = Path(args.to) if args.to is not None else default_data_root()
    with _progress_bar("data fetch", "B", args.quiet, unit_scale=True) as progress:
        summary = fetch_files(files, dest, mirror=args.mirror, progress=progress)
    print(f"{dest}: fetched {len(summary.fetched)} files ({summary.downloaded_bytes} bytes), "
          f"{len(summary.skipped)} already present")  # fmt: skip
    for group in catalogue.groups:
        if any(f.group == group.name for f in files):
            print(f"{group.name}: {group.title}; {group.licence}")
    return 0


class _OneLineParser(argparse.ArgumentParser):
    """argparse that reports usage errors as one line on stderr and exit code 2."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="jaxpose",
        description="JAX-accelerated model-based human pose, body shape and assembly parsing.",
    )
    parser.add_argument("--version", action="version", version=f"jaxpose {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    demo = sub.add_parser("demo", help="run every system on its built-in scene, print a summary")
    demo.set_defaults(run=_demo)
    asm = sub.add_parser("assembly", help="parse a block-assembly RGB-D video (paper 003)")
    asm.add_argument("video_dir", nargs="?", help="video folder (jaxpose synth blocks format)")
    asm.add_argument("--train", nargs="+", metavar="DIR", help="annotated training videos")
    asm.add_argument("--modality", choices=("rgb", "depth", "combined"), default="rgb")
    asm.add_argument("--prune", type=float, default=0.0, help="beam pruning coefficient G")
    asm.add_argument("--frames", choices=("keyframes", "all"), default="keyframes")
    asm.add_argument("--json", help="write the decoded sequence as JSON")
    asm.add_argument("--out", help="folder for overlay PNGs of the registered templates")
    asm.add_argument("--seed", type=int, default=0)
    asm.add_argument("--demo", action="store_true", help="build and parse a test-world video")
    asm.set_defaults(run=_assembly)
    synth = sub.add_parser("synth", help="render scenes of the test world")
    kinds = synth.add_subparsers(dest="kind", metavar="KIND", required=True)
    ppl = kinds.add_parser(
        "people", help="a procedural body posed by a mocap clip, from 1 or more calibrated views"
    )
    ppl.add_argument("--clip", required=True, help="BVH/AMC file or catalogued trial (10_04)")
    ppl.add_argument("--frames", required=True, help="frames A:B or A:B:S of the clip")
    ppl.add_argument("--views", type=int, default=1, help="cameras (1, or a ring, e.g. 4)")
    ppl.add_argument("--out", required=True, help="scene folder to create")
    ppl.add_argument("--seed", type=int, default=0, help="seed of everything random")
    ppl.add_argument("--size", default="640x480", help="image size WxH (default 640x480)")
    ppl.add_argument("--sex", choices=("female", "male"), default=None)
    ppl.add_argument("--backpack", action=argparse.BooleanOptionalAction, default=None)
    ppl.add_argument("--quiet", action="store_true", help="no progress bar")
    ppl.set_defaults(run=_synth_people)
    blk = kinds.add_parser(
        "blocks", help="overhead RGB-D videos of block assembly (paper 003's test world)"
    )
    blk.add_argument("--kind", choices=("controlled", "child"), default="controlled")
    blk.add_argument("--videos", type=int, default=30, help="number of videos")
    blk.add_argument("--seed", type=int, default=0, help="seed of everything random")
    blk.add_argument("--out", required=True, help="folder to create (video_000/, ..., index.json)")
    blk.add_argument("--quiet", action="store_true", help="no progress bar")
    blk.set_defaults(run=_synth_blocks)
    data = sub.add_parser("data", help="check or fetch the real data (CMU mocap, Middlebury)")
    actions = data.add_subparsers(dest="action", metavar="ACTION", required=True)
    groups = [group.name for group in load_catalogue().groups]
    status = actions.add_parser(
        "status", help="each catalogued file: present, missing or checksum mismatch"
    )
    status.add_argument("--root", help="data root to check (default: the data root)")
    status.add_argument("--only", choices=groups, help="check one data group")
    status.set_defaults(run=_data_status)
    fetch = actions.add_parser(
        "fetch", help="download the catalogued files from their sources, pinned by commit"
    )
    fetch.add_argument("--to", help="data root to fill (default: $JAXPOSE_DATA or ../shared/data)")
    fetch.add_argument("--only", choices=groups, help="fetch one data group")
    fetch.add_argument(
        "--mirror", default=DEFAULT_MIRROR, help="base URL laid out as {repo}/{commit}/{path}"
    )
    fetch.add_argument("--quiet", action="store_true", help="no progress bar")
    fetch.set_defaults(run=_data_fetch)
    return parser


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return text[0] if text else type(err).__name__


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``jaxpose`` console script; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help / --version exit 0, usage errors exit 2
        return int(exc.code or 0)
    run: Callable[[argparse.Namespace], int] | None = getattr(args, "run", None)
    if run is None:
        parser.print_help()
        return 0
    try:
        return run(args)
    except (
        ValueError,
        FileNotFoundError,
        NotADirectoryError,
        IsADirectoryError,
        PermissionError,
        FetchError,
    ) as err:
        print(f"jaxpose {args.command}: error: {_one_line(err)}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
