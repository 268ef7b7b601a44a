"""Ground-truth datasets: generation (parallel, resumable, Dask) and the HDF5 format."""

from .format import FORMAT_NAME, FORMAT_VERSION, GroundTruthDataset, load_dataset
from .generate import generate_dataset

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "GroundTruthDataset", "generate_dataset",
           "load_dataset"]
