"""pbrl.data: episode datasets in MCAP (Foxglove schemas) — :class:`EpisodeRecorder` writes rollout
TensorDicts, :class:`EpisodeDataset` reads them back lazily; ``pbrl record`` fills a file from a policy."""

from pbrl.data.mcap_reader import (
    DatasetFormatError,
    DatasetInfo,
    DatasetMismatchError,
    EpisodeDataset,
    TruncatedFileWarning,
    read_dataset_info,
)
from pbrl.data.mcap_writer import EpisodeRecorder

__all__ = [
    "EpisodeRecorder",
    "EpisodeDataset",
    "DatasetInfo",
    "DatasetFormatError",
    "DatasetMismatchError",
    "TruncatedFileWarning",
    "read_dataset_info",
]
