"""The Where-What Network (chapter 5)."""

from cortexdev.wwn.network import WhereWhatNetwork, WhereWhatPrediction, WhereWhatResponse

__all__ = ["WhereWhatNetwork", "WhereWhatPrediction", "WhereWhatResponse"]
