"""The 73 template landmarks: names, smooth tracks across bodies, anatomical placement."""

import numpy as np

from jaxpose.body import anthropometry as anth
from jaxpose.body import landmarks, mesher


def test_landmarks_are_73_distinct_and_move_smoothly_with_the_parameters():
    assert len(landmarks.LANDMARK_NAMES) == 73 == len(set(landmarks.LANDMARK_NAMES))
    a, b = anth.mean_parameters("female"), anth.mean_parameters("male")
    track = np.stack(
        [
            np.stack(list(mesher.build_body(a + t * (b - a), "male").landmarks.values()))
            for t in np.linspace(0, 1, 5)
        ]
    )
    step = np.linalg.norm(np.diff(track, axis=0), axis=-1)
    bend = np.linalg.norm(np.diff(track, 2, axis=0), axis=-1)
    assert step.max() > 0.01  # landmarks do move with the parameters ...
    assert bend.max() < 0.1 * step.max() + 1e-3  # ... along smooth paths


def test_landmark_geometry():
    sex = anth.SEXES[0]
    body = mesher.build_body(anth.sample_parameters(11, sex, 3)[0], sex)
    lm = body.landmarks
    v = np.asarray(body.vertices)
    assert lm["vertex"][1] > v[:, 1].max() - 0.01
    assert lm["sellion"][2] > 0.05 and abs(lm["sellion"][0]) < 0.02  # front of the face
    assert lm["cervicale"][2] < 0 < lm["suprasternale"][2]
    for name in landmarks.LANDMARK_NAMES:
        if name.startswith("l_"):
            left, right = lm[name], lm["r_" + name[2:]]
            assert left[0] > 0 > right[0], name
            np.testing.assert_allclose(left * (-1, 1, 1), right, atol=0.02, err_msg=name)
    assert lm["l_lateral_malleolus"][1] < lm["l_femoral_lateral_epicondyle"][1]
