"""The MANN dog dataset: parsing, cleaning, caching, windows and normalisation."""
from pathlib import Path

#: the read-only data folder that sits beside the repository (../shared)
SHARED_DIR = Path(__file__).resolve().parents[2].parent / "shared"
