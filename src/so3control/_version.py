"""The package's version: one place, imported by every module that records it (a digest, a manifest)."""

__version__ = "0.1.0"
