"""wayhome-prep: WOMD -> sharded Zarr v3 training samples for WayHome-style heatmap prediction.

Importing the package imports nothing heavy; see ``wayhome_prep.reader`` for trainers.
"""

__version__ = "0.1.0"
