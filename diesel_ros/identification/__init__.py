"""Paper section 2: neural output-error identification of the Diesel engine."""
from .nnoe import NNOE

__all__ = ["NNOE"]
