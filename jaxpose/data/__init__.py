"""The data root (DESIGN.md, "Contracts": data root): where the third-party data is read from."""

from jaxpose.data.root import data_path, data_root, default_data_root

__all__ = ["data_path", "data_root", "default_data_root"]
