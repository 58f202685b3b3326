"""Corpus preparation (`moglow prepare`), splits, and training windows cut on the fly."""

from moglow.data.corpus import Corpus, Segment
from moglow.data.describe import describe_corpus
from moglow.data.fingerprint import corpus_fingerprint
from moglow.data.manifest import FORMAT_VERSION
from moglow.data.prepare import prepare_corpus
from moglow.data.splits import SplitRange, parse_split
from moglow.data.takes import Take, find_takes
from moglow.data.windows import OrderedWindowDataset, WindowDataset

__all__ = [
    "FORMAT_VERSION",
    "Corpus",
    "OrderedWindowDataset",
    "Segment",
    "SplitRange",
    "Take",
    "WindowDataset",
    "corpus_fingerprint",
    "describe_corpus",
    "find_takes",
    "parse_split",
    "prepare_corpus",
]
