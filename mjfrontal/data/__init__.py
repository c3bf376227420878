"""Data layer: the HPID loader, the pose grid and the FaceSet every backend reads."""
from .faceset import FaceSet
from .grid import PANS, POSES, TILTS, person_of, series_id, split_series
from .hpid import HPIDError, load_hpid, resolve_path
from .sources import load_faces

__all__ = ["FaceSet", "PANS", "POSES", "TILTS", "HPIDError", "load_hpid", "person_of",
           "load_faces", "resolve_path", "series_id", "split_series"]
