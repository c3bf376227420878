"""Parameters of a procedural head. A subject is a seed: ``subject(k)`` is the same head forever.

Lengths are metres in the head frame (origin at the head centre, face along +x, +z up, +y the person's left);
colours are sRGB in [0, 1].
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

HAIR_STYLES = ("bald", "buzz", "short", "long", "bun", "curly")
BEARDS = ("none", "stubble", "moustache", "goatee", "full")

# Skin tones from light to dark; a subject's tone is interpolated along this list.
SKIN_TONES = np.array([
    (0.96, 0.84, 0.76), (0.92, 0.75, 0.64), (0.85, 0.65, 0.52), (0.76, 0.55, 0.40),
    (0.63, 0.43, 0.29), (0.48, 0.31, 0.20), (0.34, 0.22, 0.15), (0.24, 0.16, 0.11),
])
IRIS_COLOURS = {  # name: (colour, weight for light skin, weight for dark skin)
    "dark brown": ((0.20, 0.11, 0.05), 3, 10), "brown": ((0.36, 0.21, 0.09), 3, 3),
    "hazel": ((0.45, 0.36, 0.17), 2, 0.3), "green": ((0.30, 0.42, 0.27), 1.5, 0.1),
    "blue": ((0.30, 0.45, 0.66), 3, 0.1), "grey": ((0.46, 0.51, 0.55), 1.5, 0.1),
}
HAIR_COLOURS = {  # name: (colour, weight for light skin, weight for dark skin)
    "black": ((0.05, 0.04, 0.035), 2, 10), "dark brown": ((0.15, 0.09, 0.05), 4, 2),
    "brown": ((0.30, 0.18, 0.09), 4, 0.5), "light brown": ((0.48, 0.34, 0.19), 3, 0.1),
    "blonde": ((0.78, 0.64, 0.40), 2.5, 0.05), "red": ((0.55, 0.23, 0.09), 1, 0.02),
}
GREY_HAIR = {"grey": (0.56, 0.55, 0.53), "white": (0.86, 0.85, 0.82)}
GLASSES_COLOURS = ((0.05, 0.05, 0.05), (0.30, 0.18, 0.08), (0.70, 0.70, 0.72), (0.55, 0.10, 0.10))

Colour = tuple[float, float, float]


@dataclass(frozen=True)
class HeadParams:
    """One head (and the session it was shot in: the last two fields are read by the studio only)."""

    seed: int
    # skull: half sizes and shape factors
    depth: float          # front/back half depth scale (about 0.09-0.10)
    width: float          # half width at the temples (about 0.07-0.08)
    height: float         # half height from the centre to the crown / chin (about 0.11-0.12)
    face_width: float     # width of the cheeks and jaw relative to the default (0.9 .. 1.12)
    jaw: float            # width of the jaw relative to the default (0.8 narrow .. 1.2 square)
    chin: float           # forward reach of the chin relative to the default (0.85 .. 1.15)
    cheeks: float         # cheekbone prominence, metres of relief
    skin: Colour
    lips: Colour
    # eyes
    eye_spacing: float    # half the distance between the eye centres
    eye_height: float     # z of the eyes
    eye_radius: float
    eye_open: float       # lid opening, half height in metres
    iris: Colour
    # brows
    brow_height: float    # above the eye centre
    brow_thickness: float
    brow_tilt: float      # outer end above (+) or below (-) the inner end
    brow_colour: Colour
    # nose
    nose_length: float    # bridge to tip, vertically
    nose_width: float     # half width of the nose base
    nose_depth: float     # how far the tip stands out of the face
    # mouth
    mouth_width: float    # half width
    mouth_height: float   # z of the lips' line
    lip_thickness: float  # of the lower lip; the upper lip is a bit thinner
    smile: float          # corners up (+) or down (-), metres
    mouth_open: float     # gap between the lips, metres
    # ears
    ear_size: float       # half height
    ear_angle: float      # flare away from the head, degrees
    # hair
    hair_style: str       # one of HAIR_STYLES
    hair_colour: Colour
    hair_thickness: float
    hairline: float       # z of the hairline at the forehead
    hair_length: float    # how far long hair falls below the head centre (metres, positive)
    # extras
    glasses: bool
    glasses_colour: Colour
    glasses_round: bool
    beard: str            # one of BEARDS
    # the session (studio only)
    key_light: float      # azimuth of the key light relative to the camera, degrees (+ = camera's left)
    exposure: float       # overall light level, about 1


def subject(k: int) -> HeadParams:
    """The head of subject ``k`` (any int >= 0), drawn from ``numpy.random.default_rng(k)``."""
    if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or k < 0:
        raise ValueError(f"subject k must be an int >= 0, got {k!r}")
    rng = np.random.default_rng(int(k))
    u = rng.uniform
    male = rng.random() < 0.5
    age = u(0, 1)  # 0 young .. 1 older: greying and baldness
    tone = rng.beta(1.2, 1.5)  # 0 light .. 1 dark
    skin = _skin(tone, rng)
    scale = u(0.95, 1.05) * (1.02 if male else 0.98)

    dark = tone > 0.55
    hair_colour = _pick(HAIR_COLOURS, dark, rng)
    if age > 0.85:
        hair_colour = GREY_HAIR["white" if age > 0.95 else "grey"]
    style_weights = {"bald": 1.5 * age if male else 0.0, "buzz": 2 if male else 0.3, "short": 4 if male else 1.5,
                     "long": 0.2 if male else 4, "bun": 0.1 if male else 2, "curly": 1.2 if dark else 0.6}
    hair_style = _pick_name(style_weights, rng)
    beard_weights = {"none": 3, "stubble": 1.2, "moustache": 0.6, "goatee": 0.6, "full": 1.2} if male else {"none": 1}
    beard = _pick_name(beard_weights, rng)

    brow_colour = tuple(float(c) for c in np.asarray(hair_colour) * (0.7 if sum(hair_colour) > 1.2 else 1.0))
    lips = tuple(float(c) for c in np.clip(np.asarray(skin) * (0.86, 0.66, 0.66) + (0.04, 0.0, 0.0), 0, 1))
    return HeadParams(
        seed=int(k),
        depth=scale * u(0.95, 1.05), width=scale * u(0.92, 1.08) * (1.02 if male else 0.98),
        height=scale * u(0.94, 1.06), face_width=u(0.9, 1.12),
        jaw=u(0.95, 1.2) if male else u(0.8, 1.02), chin=u(0.85, 1.2), cheeks=u(0.0, 0.005),
        skin=skin, lips=lips,
        eye_spacing=u(0.028, 0.035), eye_height=u(-0.006, 0.008), eye_radius=u(0.0115, 0.0125),
        eye_open=u(0.0036, 0.0056), iris=_pick(IRIS_COLOURS, dark, rng),
        brow_height=u(0.014, 0.02), brow_thickness=u(0.006, 0.009) if male else u(0.0045, 0.0065),
        brow_tilt=u(-0.003, 0.004), brow_colour=brow_colour,
        nose_length=u(0.038, 0.054), nose_width=u(0.011, 0.018) * (1.12 if dark else 1.0),
        nose_depth=u(0.013, 0.021),
        mouth_width=u(0.02, 0.028), mouth_height=u(-0.07, -0.057),
        lip_thickness=u(0.0045, 0.0085) * (1.15 if dark else 1.0),
        smile=u(-0.001, 0.003), mouth_open=0.0,
        ear_size=u(0.026, 0.032), ear_angle=u(10, 28),
        hair_style=hair_style, hair_colour=tuple(float(c) for c in hair_colour),
        hair_thickness={"bald": 0.0, "buzz": u(0.002, 0.004), "short": u(0.008, 0.018), "long": u(0.010, 0.018),
                        "bun": u(0.005, 0.009), "curly": u(0.022, 0.04)}[hair_style],
        hairline=u(0.055, 0.075) + (0.02 * age if male else 0.0), hair_length=u(0.12, 0.24),
        glasses=bool(rng.random() < 0.3),
        glasses_colour=GLASSES_COLOURS[int(rng.integers(len(GLASSES_COLOURS)))],
        glasses_round=bool(rng.random() < 0.4),
        beard=beard,
        key_light=u(-35, 35), exposure=u(0.92, 1.08),
    )


def series_variant(params: HeadParams, series: int) -> HeadParams:
    """The head as shot in HPID series 1 or 2: series 1 is ``params``; series 2 differs a little
    (lighting, expression, hair), drawn from ``default_rng([params.seed, series])``."""
    if series not in (1, 2):
        raise ValueError(f"series must be 1 or 2, got {series!r}")
    if series == 1:
        return params
    rng = np.random.default_rng([params.seed, series])
    n = rng.normal
    return replace(
        params,
        smile=float(np.clip(params.smile + n(0, 0.0015), -0.002, 0.005)),
        mouth_open=float(max(0.0, n(0.0008, 0.0008))),
        brow_height=params.brow_height + n(0, 0.0015),
        eye_open=float(np.clip(params.eye_open + n(0, 0.0004), 0.0032, 0.0058)),
        hair_thickness=params.hair_thickness * float(np.clip(1 + n(0, 0.12), 0.8, 1.25)),
        key_light=float(params.key_light + n(0, 12)),
        exposure=float(np.clip(params.exposure * (1 + n(0, 0.05)), 0.85, 1.15)),
    )


def _skin(tone: float, rng: np.random.Generator) -> Colour:
    pos = tone * (len(SKIN_TONES) - 1)
    i = min(int(pos), len(SKIN_TONES) - 2)
    base = SKIN_TONES[i] + (pos - i) * (SKIN_TONES[i + 1] - SKIN_TONES[i])
    jitter = 1 + rng.normal(0, 0.025, 3) * (1.0, 0.8, 1.2)  # a little warmer or cooler
    return tuple(float(c) for c in np.clip(base * jitter, 0, 1))


def _pick(table: dict, dark: bool, rng: np.random.Generator) -> Colour:
    names = list(table)
    weights = np.array([table[n][2 if dark else 1] for n in names], float)
    colour = table[names[int(rng.choice(len(names), p=weights / weights.sum()))]][0]
    return tuple(float(c) for c in colour)


def _pick_name(weights: dict[str, float], rng: np.random.Generator) -> str:
    names = list(weights)
    w = np.array([weights[n] for n in names], float)
    return names[int(rng.choice(len(names), p=w / w.sum()))]
