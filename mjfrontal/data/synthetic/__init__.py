"""Procedural 3D heads: a built-in stand-in for the HPID for users without it.

``subject(k)`` is a head (the same for a given k, forever), ``add_head`` puts one on any MjSpec body,
``Studio`` renders HPID-like frames and face boxes, ``export_hpid`` writes a whole HPID-layout folder that
``load_hpid`` reads, and ``contact_sheet`` draws a few for a look.
"""
from .contact_sheet import contact_sheet
from .export import export_hpid, person_subject
from .head import BEARDS, HAIR_STYLES, HeadParams, series_variant, subject
from .mjcf import FacePoints, add_head
from .studio import Studio, camera_pose

__all__ = ["BEARDS", "HAIR_STYLES", "FacePoints", "HeadParams", "Studio", "add_head", "camera_pose",
           "contact_sheet", "export_hpid", "person_subject", "series_variant", "subject"]
