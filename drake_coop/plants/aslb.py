"""ASLB biped (dissertation 6.1): parameters and URDF text of the floating base with two 5R legs.

The dissertation gives the kinematic structure (Fig. 6.2: a shoulder revolute joint about the body
x axis followed by a planar 5R mechanism, point feet) but no link lengths or masses. The set below is
ours, chosen so that the dissertation's initial feet positions r_2 = [0.01, -0.344, 0.063] and
r_3 = [0.045, -0.344, -0.239] (body frame: x forward, y up, z to the right leg) are reached with the
knees in their working assembly mode, and the legs are light against the base (documented in
``models/aslb/README.md``).

Body frame F_B: x forward, y up. The shoulder joint of leg i sits at ``a0_i`` with axis x. In the
shoulder frame the 5R mechanism lies in the x-y plane at lateral offset ``d_i``; its actuated joints
1 and 3 sit at ``a12`` and ``a14`` (axis z), joint 1 carries link a2 and, through passive joint 2,
link a3 to the closing point v; joint 3 carries link a4 and, through passive joint 4, link a5 to v,
extended by a6 to the foot c. All joint angles are measured from the shoulder frame's x axis
(theta_12 = theta_1 + theta_2, theta_34 = theta_3 + theta_4 are the absolute link angles).

The URDF cannot express the loop: it is the tree base -> shoulder -> (link1 -> link2) and
(link3 -> link4); frames ``v_a_{R,L}`` on link2 and ``v_b_{R,L}`` on link4 mark the two copies of
point v, closed in MultibodyPlant by a constraint (:mod:`drake_coop.systems.aslb`).

Examples
--------
>>> p = AslbParameters()
>>> round(p.total_mass, 3), round(p.leg_mass / p.base_mass, 3)
(5.92, 0.092)
>>> "<robot name=\\"aslb\\">" in aslb_urdf(p)
True
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_coop.errors import DimensionError, OptionError

__all__ = ["AslbParameters", "LEGS", "LEG_SIGN", "JOINTS", "aslb_urdf", "aslb_model_dir",
           "aslb_urdf_path", "write_aslb_urdf", "DISSERTATION_FEET"]

LEGS = ("R", "L")
#: lateral side of each leg in the body frame (+z: right leg, agent 2)
LEG_SIGN = {"R": 1.0, "L": -1.0}
#: the five joints of a leg, in the dissertation's order theta_0..theta_4
JOINTS = ("shoulder", "hip1", "knee2", "hip3", "knee4")
#: the dissertation's initial feet positions (6.4): agent 2 (right) and agent 3 (left)
DISSERTATION_FEET = {"R": np.array([0.01, -0.344, 0.063]), "L": np.array([0.045, -0.344, -0.239])}


@dataclass(frozen=True)
class AslbParameters:
    """Geometry [m], masses [kg] and contact settings of ASLB (our choice; see the README table).

    Attributes
    ----------
    a0 : tuple of 3 floats
        Shoulder joint position of the right leg in F_B; the left one is mirrored in z.
    d : float
        Lateral offset of the 5R plane from the shoulder joint (outwards), the dissertation's
        a_14,z (= a_142,z here, a_2,z = 0).
    a12, a14 : tuple of 2 floats
        In-plane positions of the actuated joints 1 and 3 in the shoulder frame.
    a2, a3, a4, a5, a6 : float
        Link lengths (a5 + a6 is the distal link from joint 4 through v to the foot).
    base_mass, shoulder_mass, link_mass, foot_link_mass : float
    base_size : tuple of 3 floats
        Box dimensions of the base (x, y, z), uniform density, centred at the F_B origin.
    link_radius : float
        Radius of the thin-rod links (inertia about the rod axis, visuals).
    foot_radius : float
        Radius of the contact sphere at the foot (physics only; kinematics uses its centre).
    """

    a0: tuple = (0.0, -0.03, 0.131)
    d: float = 0.02
    a12: tuple = (0.02, -0.02)
    a14: tuple = (-0.02, -0.02)
    a2: float = 0.09
    a3: float = 0.20
    a4: float = 0.09
    a5: float = 0.20
    a6: float = 0.04
    base_mass: float = 5.0
    shoulder_mass: float = 0.2
    link_mass: float = 0.06
    foot_link_mass: float = 0.08
    base_size: tuple = (0.12, 0.10, 0.36)
    link_radius: float = 0.008
    foot_radius: float = 0.01

    def __post_init__(self):
        for name in ("a0",):
            if len(getattr(self, name)) != 3:
                raise DimensionError(f"AslbParameters.{name}: expected 3 entries, got {len(getattr(self, name))}")
        for name in ("a12", "a14"):
            if len(getattr(self, name)) != 2:
                raise DimensionError(f"AslbParameters.{name}: expected 2 entries, got {len(getattr(self, name))}")
        for name in ("a2", "a3", "a4", "a5", "a6", "base_mass", "shoulder_mass", "link_mass",
                     "foot_link_mass", "link_radius", "foot_radius"):
            if not getattr(self, name) > 0:
                raise DimensionError(f"AslbParameters.{name}: must be > 0, got {getattr(self, name)}")

    @property
    def leg_mass(self) -> float:
        """Mass of one leg (shoulder body and four links)."""
        return self.shoulder_mass + 3 * self.link_mass + self.foot_link_mass

    @property
    def total_mass(self) -> float:
        """Mass of the robot."""
        return self.base_mass + 2 * self.leg_mass

    def shoulder_position(self, leg: str) -> np.ndarray:
        """a_0 of a leg in F_B (the left leg mirrors the right one in z)."""
        a0 = np.array(self.a0, float)
        a0[2] *= LEG_SIGN[_leg(leg)]
        return a0

    def plane_offset(self, leg: str) -> float:
        """Lateral offset of the leg's 5R plane in its shoulder frame (outwards)."""
        return LEG_SIGN[_leg(leg)] * self.d


def _leg(leg: str) -> str:
    if leg not in LEGS:
        raise OptionError(f"leg must be one of {LEGS}, got {leg!r}")
    return leg


def _f(x) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.atleast_1d(x))


def _rod_inertial(m: float, length: float, r: float) -> str:
    """A thin rod along x from the frame origin: COM at length/2."""
    ia = 0.5 * m * r * r
    it = m * (3 * r * r + length * length) / 12.0
    return (f'<inertial><origin xyz="{_f([length / 2, 0, 0])}"/><mass value="{m:.9g}"/>'
            f'<inertia ixx="{ia:.9g}" iyy="{it:.9g}" izz="{it:.9g}" ixy="0" ixz="0" iyz="0"/></inertial>')


def _rod_visual(length: float, r: float, rgba: str) -> str:
    return (f'<visual><origin xyz="{_f([length / 2, 0, 0])}" rpy="0 1.5707963267949 0"/>'
            f'<geometry><cylinder radius="{r:.9g}" length="{length:.9g}"/></geometry>'
            f'<material name="m{rgba.replace(" ", "_").replace(".", "")}"><color rgba="{rgba}"/></material></visual>')


def _link(name: str, body: str) -> str:
    return f'  <link name="{name}">{body}</link>\n'


def _joint(name: str, kind: str, parent: str, child: str, xyz, axis) -> str:
    limit = '<limit effort="50" velocity="50" lower="-6.3" upper="6.3"/>' if kind == "revolute" else ""
    return (f'  <joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{_f(xyz)}"/><axis xyz="{_f(axis)}"/>{limit}</joint>\n')


def _leg_urdf(p: AslbParameters, leg: str, actuators: bool) -> str:
    r = p.link_radius
    a0, d = p.shoulder_position(leg), p.plane_offset(leg)
    out = []
    sh = f"shoulder_{leg}"
    ib = 0.04 ** 2 * p.shoulder_mass / 6.0
    out.append(_link(sh, f'<inertial><origin xyz="0 0 {d:.9g}"/><mass value="{p.shoulder_mass:.9g}"/>'
                         f'<inertia ixx="{ib:.9g}" iyy="{ib:.9g}" izz="{ib:.9g}" ixy="0" ixz="0" iyz="0"/>'
                         f'</inertial><visual><origin xyz="0 0 {d:.9g}"/><geometry><box size="0.06 0.04 0.04"/>'
                         f'</geometry><material name="grey"><color rgba="0.5 0.5 0.5 1"/></material></visual>'))
    out.append(_joint(f"shoulder_{leg}", "revolute", "base", sh, a0, [1, 0, 0]))
    chain = [(f"link1_{leg}", f"hip1_{leg}", sh, [p.a12[0], p.a12[1], d], p.a2, p.link_mass),
             (f"link2_{leg}", f"knee2_{leg}", f"link1_{leg}", [p.a2, 0, 0], p.a3, p.link_mass),
             (f"link3_{leg}", f"hip3_{leg}", sh, [p.a14[0], p.a14[1], d], p.a4, p.link_mass),
             (f"link4_{leg}", f"knee4_{leg}", f"link3_{leg}", [p.a4, 0, 0], p.a5 + p.a6, p.foot_link_mass)]
    for link, joint, parent, xyz, length, m in chain:
        color = "0.2 0.4 0.8 1" if leg == "R" else "0.8 0.3 0.2 1"
        out.append(_link(link, _rod_inertial(m, length, r) + _rod_visual(length, r, color)))
        out.append(_joint(joint, "revolute", parent, link, xyz, [0, 0, 1]))
    # marker frames: the two copies of v, and the foot
    for name, parent, x in ((f"v_a_{leg}", f"link2_{leg}", p.a3), (f"v_b_{leg}", f"link4_{leg}", p.a5),
                            (f"foot_{leg}", f"link4_{leg}", p.a5 + p.a6)):
        body = ""
        if name.startswith("foot"):
            body = (f'<collision><geometry><sphere radius="{p.foot_radius:.9g}"/></geometry></collision>'
                    f'<visual><geometry><sphere radius="{p.foot_radius:.9g}"/></geometry>'
                    f'<material name="black"><color rgba="0.1 0.1 0.1 1"/></material></visual>')
        out.append(_link(name, body))
        out.append(_joint(name + "_fixed", "fixed", parent, name, [x, 0, 0], [1, 0, 0]))
    if actuators:
        for j in ("shoulder", "hip1", "hip3"):
            out.append(f'  <transmission name="{j}_{leg}_tr" type="SimpleTransmission">'
                       f'<actuator name="{j}_{leg}_motor"/><joint name="{j}_{leg}"/>'
                       f'<mechanicalReduction>1</mechanicalReduction></transmission>\n')
    return "".join(out)


def aslb_urdf(params: AslbParameters | None = None, legs=LEGS, base_mass: bool = True,
              actuators: bool = True) -> str:
    """The URDF text of ASLB, or of one agent's sub-model.

    Parameters
    ----------
    params : AslbParameters, optional
    legs : sequence of "R", "L"
        Legs to include; ``("R",)`` with ``base_mass=False`` is agent 2's sub-model (a massless
        node at the base frame carrying the right leg), ``()`` with ``base_mass=True`` agent 1.
    base_mass : bool
        Give the base link its mass (False: a negligible 1e-9 kg point, the agent's node).
    actuators : bool
        Add transmissions for the three actuated joints of each leg.

    Returns
    -------
    str
    """
    p = AslbParameters() if params is None else params
    for leg in legs:
        _leg(leg)
    sx, sy, sz = p.base_size
    if base_mass:
        m = p.base_mass
        ixx, iyy, izz = m * (sy * sy + sz * sz) / 12, m * (sx * sx + sz * sz) / 12, m * (sx * sx + sy * sy) / 12
        base = (f'<inertial><origin xyz="0 0 0"/><mass value="{m:.9g}"/><inertia ixx="{ixx:.9g}" '
                f'iyy="{iyy:.9g}" izz="{izz:.9g}" ixy="0" ixz="0" iyz="0"/></inertial>'
                f'<visual><geometry><box size="{_f(p.base_size)}"/></geometry>'
                f'<material name="base"><color rgba="0.7 0.7 0.75 1"/></material></visual>')
    else:
        base = ('<inertial><origin xyz="0 0 0"/><mass value="1e-9"/><inertia ixx="1e-12" iyy="1e-12" '
                'izz="1e-12" ixy="0" ixz="0" iyz="0"/></inertial>')
    text = ['<?xml version="1.0"?>\n', '<!-- generated by drake_coop.plants.aslb.aslb_urdf; do not edit -->\n',
            '<robot name="aslb">\n', _link("base", base)]
    for leg in legs:
        text.append(_leg_urdf(p, leg, actuators))
    text.append("</robot>\n")
    return "".join(text)


def aslb_model_dir() -> Path:
    """The repository's ``models/aslb`` folder."""
    return Path(__file__).resolve().parents[2] / "models" / "aslb"


def aslb_urdf_path() -> Path:
    """Path of the bundled ``models/aslb/aslb.urdf`` (the default parameters)."""
    return aslb_model_dir() / "aslb.urdf"


def write_aslb_urdf(path=None, params: AslbParameters | None = None) -> Path:
    """Write the full-robot URDF (default: the bundled file) and return its path."""
    path = aslb_urdf_path() if path is None else Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(aslb_urdf(params), encoding="utf-8")
    return path
