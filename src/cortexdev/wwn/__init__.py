"""The Where-What Network (chapter 5)."""

from cortexdev.wwn.network import WhereWhatNetwork, WhereWhatPrediction

__all__ = ["WhereWhatNetwork", "WhereWhatPrediction"]
