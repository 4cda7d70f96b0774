"""File output at the edge of the package."""

from .atomic import atomic_write_bytes, atomic_write_text
from .checkpoint import read_checkpoint, write_checkpoint

__all__ = ["atomic_write_bytes", "atomic_write_text", "read_checkpoint", "write_checkpoint"]
