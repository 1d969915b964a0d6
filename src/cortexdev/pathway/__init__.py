"""The sensorimotor pathway of chapter 4: attention windows, V1 filters, sparse coding, the in-place network."""

from cortexdev.pathway.attention import PinholeCamera, attention_windows, cut_window, effective_returns, window_box
from cortexdev.pathway.filters import FilterBank, develop_filters
from cortexdev.pathway.network import LITERAL, SensorimotorPathway
from cortexdev.pathway.pooled import PooledCoder, small_filter_bank
from cortexdev.pathway.scenes import TEN_CLASSES, TWO_CLASSES, SceneConfig, WindowSet, simulate
from cortexdev.pathway.sparse import SparseCoder, default_filter_bank

__all__ = [
    "FilterBank",
    "LITERAL",
    "PinholeCamera",
    "PooledCoder",
    "SceneConfig",
    "SensorimotorPathway",
    "SparseCoder",
    "TEN_CLASSES",
    "TWO_CLASSES",
    "WindowSet",
    "attention_windows",
    "cut_window",
    "default_filter_bank",
    "develop_filters",
    "effective_returns",
    "simulate",
    "small_filter_bank",
    "window_box",
]
