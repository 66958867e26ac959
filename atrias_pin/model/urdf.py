"""Generate the ATRIAS-on-boom URDF from a parameter preset.

``urdf/atrias.urdf`` in the repository is this generator's output for the ``paper`` preset (a test
checks they are identical). Conventions, all at q = 0:

* World: z up. The boom's vertical post is the world z axis; the boom points along -y, so a positive
  ``boom_yaw`` moves the robot towards +x (forward). ``boom_roll`` turns about -x: positive raises the
  boom end. The pitch mount is slanted by ``mount_slant_deg`` so that the torso is upright when
  ``boom_roll`` equals the slant. ``torso_pitch`` turns about +y: positive leans the torso forward.
* Robot: facing +x; "left" is the post side (+y), "right" the outer side.
* Sagittal joints turn about +y. A segment link extends along its local +z, so a segment's joint angle
  is the authors' segment angle theta, measured from straight up towards forward: theta = pi is
  straight down. ``<side>_thigh_front`` is the front proximal segment (the authors' "thigh", motor B),
  ``<side>_thigh_back`` the back one (their "shin", motor A). The lower leg hangs from the front
  segment's end (joint ``<side>_lower_leg``, angle = splay rho = theta_back - theta_front), the
  four-bar link from the back segment's end (joint ``<side>_four_bar``, angle = -rho).
* Loop closures are declared as pairs of massless links fixed to the two bodies that close the loop,
  named ``closing_<name>_1`` and ``closing_<name>_2`` (the onshape-to-robot convention); their origins
  must coincide in every valid configuration.
* Motors: ``<side>_motor_front`` and ``<side>_motor_back`` are the SEA rotors' gear-output angles,
  coaxial with the segments. Each ``<transmission>`` names the joint it drives, the reduction and the
  motor's rotor inertia (``<rotorInertia>``, kg m^2, motor side); the loader turns those into
  Pinocchio armature (J N^2 seen at the joint).
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

from .params import RobotParams, Segment

SIDES = ("left", "right")
SIDE_SIGN = {"left": 1.0, "right": -1.0}

# Visual colours (RGBA)
_COLOURS = {
    "boom": "0.55 0.57 0.60 1",
    "torso": "0.20 0.22 0.26 1",
    "motor": "0.75 0.12 0.10 1",
    "carbon": "0.12 0.12 0.12 1",
    "link": "0.85 0.55 0.10 1",
    "foot": "0.10 0.10 0.10 1",
    "rotor": "0.80 0.80 0.82 1",
}

# Lumped length of the boom's far side where the counterweight hangs is the robot's centreline
# distance from the roll axis, so that the counterweight's moment cancels its own mass at the robot.


def _f(x: float) -> str:
    s = repr(float(x))
    return "0" if s in ("0.0", "-0.0") else s


def _v(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _inertial(mass: float, com, ixx, iyy, izz, ixy=0.0, ixz=0.0, iyz=0.0) -> str:
    return (
        "    <inertial>\n"
        f"      <origin xyz=\"{_v(*com)}\" rpy=\"0 0 0\"/>\n"
        f"      <mass value=\"{_f(mass)}\"/>\n"
        f"      <inertia ixx=\"{_f(ixx)}\" ixy=\"{_f(ixy)}\" ixz=\"{_f(ixz)}\" iyy=\"{_f(iyy)}\" "
        f"iyz=\"{_f(iyz)}\" izz=\"{_f(izz)}\"/>\n"
        "    </inertial>\n"
    )


def _visual(shape: str, xyz=(0, 0, 0), rpy=(0, 0, 0), colour: str = "link", collision=False) -> str:
    tags = ["visual"] + (["collision"] if collision else [])
    out = ""
    for tag in tags:
        mat = f"      <material name={quoteattr(colour)}/>\n" if tag == "visual" else ""
        out += (
            f"    <{tag}>\n"
            f"      <origin xyz=\"{_v(*xyz)}\" rpy=\"{_v(*rpy)}\"/>\n"
            f"      <geometry>{shape}</geometry>\n"
            f"{mat}"
            f"    </{tag}>\n"
        )
    return out


def _box(x, y, z) -> str:
    return f"<box size=\"{_v(x, y, z)}\"/>"


def _cyl(radius, length) -> str:
    return f"<cylinder radius=\"{_f(radius)}\" length=\"{_f(length)}\"/>"


def _sphere(radius) -> str:
    return f"<sphere radius=\"{_f(radius)}\"/>"


def _link(name: str, body: str = "") -> str:
    return f"  <link name={quoteattr(name)}>\n{body}  </link>\n"


def _joint(name, kind, parent, child, xyz=(0, 0, 0), rpy=(0, 0, 0), axis=None, limits=None,
           effort=0.0, velocity=100.0) -> str:
    out = f"  <joint name={quoteattr(name)} type=\"{kind}\">\n"
    out += f"    <parent link={quoteattr(parent)}/>\n    <child link={quoteattr(child)}/>\n"
    out += f"    <origin xyz=\"{_v(*xyz)}\" rpy=\"{_v(*rpy)}\"/>\n"
    if axis is not None:
        out += f"    <axis xyz=\"{_v(*axis)}\"/>\n"
    if limits is not None:
        out += (f"    <limit lower=\"{_f(limits[0])}\" upper=\"{_f(limits[1])}\" "
                f"effort=\"{_f(effort)}\" velocity=\"{_f(velocity)}\"/>\n")
    out += "  </joint>\n"
    return out


def _segment_inertial(seg: Segment) -> str:
    i_normal, i_hinge = seg.inertia
    i_axial = 0.01 * min(i_normal, i_hinge)  # thin tube: negligible moment about its own axis
    return _inertial(seg.mass, (seg.com_normal, 0.0, seg.com_along), i_normal, i_hinge, i_axial)


def _segment_visual(length: float, radius: float, colour: str) -> str:
    return _visual(_cyl(radius, length), xyz=(0, 0, length / 2), colour=colour)


def _transmission(joint: str, actuator: str, reduction: float, rotor_inertia: float) -> str:
    return (
        f"  <transmission name={quoteattr(actuator + '_transmission')}>\n"
        "    <type>transmission_interface/SimpleTransmission</type>\n"
        f"    <joint name={quoteattr(joint)}>\n"
        "      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>\n"
        "    </joint>\n"
        f"    <actuator name={quoteattr(actuator)}>\n"
        f"      <mechanicalReduction>{_f(reduction)}</mechanicalReduction>\n"
        f"      <rotorInertia>{_f(rotor_inertia)}</rotorInertia>\n"
        "    </actuator>\n"
        "  </transmission>\n"
    )


def counterweight_lever_arm(params: RobotParams) -> float:
    """Distance (m) from the boom roll axis to the counterweight, on the far side of the post.

    Chosen equal to the robot centreline's distance along the boom, so that the counterweight's
    moment cancels the weight of ``counterweight_mass`` at the robot: the effective gravity of the
    sheet, g (m - m_cw) / m.
    """
    return params.geometry.boom_length + params.geometry.mount_to_centreline


def generate_urdf(params: RobotParams) -> str:
    """Return the URDF (XML text) of ATRIAS on its boom for ``params``."""
    g = params.geometry
    b = params.boom
    tr = params.transmission
    lim = params.limits
    deg = math.radians
    out = ['<?xml version="1.0"?>\n',
           f"<!-- ATRIAS biped on its boom, generated by atrias_pin.model.urdf from preset "
           f"'{params.name}'. Do not edit by hand: edit the preset and regenerate. -->\n",
           '<robot name="atrias">\n']
    for name, rgba in _COLOURS.items():
        out.append(f"  <material name=\"{name}\"><color rgba=\"{rgba}\"/></material>\n")

    # --- boom -------------------------------------------------------------------------------
    h = g.boom_roll_axis_height
    out.append(_link("world"))
    out.append(_link("boom_post", _visual(_cyl(0.05, h), xyz=(0, 0, h / 2), colour="boom")))
    out.append(_joint("boom_post_mount", "fixed", "world", "boom_post"))
    iyx, iys, iyz = b.yaw_shaft_inertia
    out.append(_link(
        "boom_yaw_shaft",
        _inertial(b.yaw_shaft_mass, (0, 0, -h / 2), iyx, iys, iyz)
        + _visual(_cyl(0.08, 0.12), colour="boom"),
    ))
    out.append(_joint("boom_yaw", "revolute", "boom_post", "boom_yaw_shaft", xyz=(0, 0, h),
                      axis=(0, 0, 1), limits=(-1e4, 1e4)))
    t_normal, t_normal2 = b.tube_inertia
    r_cw = counterweight_lever_arm(params)
    out.append(_link(
        "boom_tube",
        _inertial(b.tube_mass, (0, -b.tube_com, 0), t_normal, 0.01 * min(t_normal, t_normal2),
                  t_normal2)
        + _visual(_cyl(0.025, g.boom_length + r_cw), xyz=(0, (r_cw - g.boom_length) / 2, 0),
                  rpy=(math.pi / 2, 0, 0), colour="boom"),
    ))
    out.append(_joint("boom_roll", "revolute", "boom_yaw_shaft", "boom_tube", axis=(-1, 0, 0),
                      limits=(-1.0, 1.0)))
    cw_body = _visual(_cyl(0.12, 0.15), rpy=(math.pi / 2, 0, 0), colour="boom")
    if b.counterweight_mode == "body":
        cw_body = _inertial(b.counterweight_mass, (0, 0, 0), 0.02, 0.02, 0.02) + cw_body
    out.append(_link("boom_counterweight", cw_body))
    out.append(_joint("boom_counterweight_mount", "fixed", "boom_tube", "boom_counterweight",
                      xyz=(0, r_cw, 0)))

    # --- torso --------------------------------------------------------------------------------
    ti = params.torso.inertia
    hip_xyz = (0.0, -g.mount_to_centreline, -g.mount_to_hip_vertical)
    out.append(_link(
        "torso",
        _inertial(params.torso.mass, params.torso.com, *ti)
        + _visual(_box(0.22, 0.16, 0.50), xyz=(0, -g.mount_to_centreline, -g.mount_to_hip_vertical
                                                  + 0.30), colour="torso")
        + _visual(_box(0.06, g.mount_to_centreline, 0.06), xyz=(0, -g.mount_to_centreline / 2, 0),
                  colour="boom"),
    ))
    out.append(_joint("torso_pitch", "revolute", "boom_tube", "torso", xyz=(0, -g.boom_length, 0),
                      rpy=(deg(g.mount_slant_deg), 0, 0), axis=(0, 1, 0),
                      limits=(-math.pi / 2, math.pi / 2)))

    # --- legs ---------------------------------------------------------------------------------
    hs = params.hip_shaft
    seg_r = 0.015
    for side in SIDES:
        s = SIDE_SIGN[side]
        plane = (0.0, s * g.hip_lateral_offset, 0.0)
        shaft = f"{side}_hip_shaft"
        out.append(_link(
            shaft,
            _inertial(hs.mass, (0, s * hs.com_lateral, hs.com_up), hs.inertia[0], hs.inertia[1],
                      hs.inertia[2], iyz=s * hs.inertia_lateral_up_product)
            + _visual(_cyl(0.09, 0.22), xyz=(0, s * g.hip_lateral_offset, 0.02),
                      rpy=(math.pi / 2, 0, 0), colour="motor")
            + _visual(_box(0.08, g.hip_lateral_offset, 0.08), xyz=(0, s * g.hip_lateral_offset / 2, 0),
                      colour="motor"),
        ))
        out.append(_joint(f"{side}_hip_abduction", "revolute", "torso", shaft, xyz=hip_xyz,
                          axis=(s, 0, 0), limits=tuple(deg(a) for a in lim.abduction_deg),
                          effort=lim.abduction_torque))
        # proximal segments and their rotors
        for part, seg, length, rng, colour in (
            ("front", params.thigh, g.segment_length, lim.thigh_deg, "carbon"),
            ("back", params.shin, g.shin_length, lim.shin_deg, "carbon"),
        ):
            link = f"{side}_thigh_{part}_link"
            out.append(_link(link, _segment_inertial(seg) + _segment_visual(length, seg_r, colour)))
            out.append(_joint(f"{side}_thigh_{part}", "revolute", shaft, link, xyz=plane,
                              axis=(0, 1, 0), limits=(deg(rng[0]), deg(rng[1])),
                              effort=lim.sagittal_torque))
            rotor = f"{side}_rotor_{part}"
            j = tr.sagittal_rotor_inertia
            out.append(_link(
                rotor,
                _inertial(tr.rotor_mass, (0, 0, 0), j / 2, j, j / 2)
                + _visual(_cyl(0.05, 0.02), xyz=(0, s * (0.03 if part == "front" else 0.055), 0),
                          rpy=(math.pi / 2, 0, 0), colour="rotor")
                + _visual(_box(0.015, 0.015, 0.06), xyz=(0, s * (0.03 if part == "front" else 0.055),
                                                        0.04), colour="motor"),
            ))
            out.append(_joint(f"{side}_motor_{part}", "revolute", shaft, rotor, xyz=plane,
                              axis=(0, 1, 0), limits=(deg(rng[0]) - 1.0, deg(rng[1]) + 1.0),
                              effort=lim.sagittal_torque))
        # distal links
        lower = f"{side}_lower_leg_link"
        out.append(_link(lower, _segment_inertial(params.lower_leg)
                         + _segment_visual(g.segment_length, seg_r, "link")))
        out.append(_joint(f"{side}_lower_leg", "revolute", f"{side}_thigh_front_link", lower,
                          xyz=(0, 0, g.segment_length), axis=(0, 1, 0),
                          limits=(deg(lim.splay_deg[0]), deg(lim.splay_deg[1]))))
        fbl = f"{side}_four_bar_link"
        out.append(_link(fbl, _segment_inertial(params.four_bar_link)
                         + _segment_visual(g.segment_length, seg_r, "link")))
        out.append(_joint(f"{side}_four_bar", "revolute", f"{side}_thigh_back_link", fbl,
                          xyz=(0, 0, g.shin_length), axis=(0, 1, 0),
                          limits=(-deg(lim.splay_deg[1]), -deg(lim.splay_deg[0]))))
        # foot and loop-closure frames
        out.append(_link(f"{side}_foot", _visual(_sphere(g.foot_radius), colour="foot", collision=True)))
        out.append(_joint(f"{side}_foot_mount", "fixed", lower, f"{side}_foot",
                          xyz=(0, 0, g.segment_length)))
        name = f"{side}_four_bar"
        out.append(_link(f"closing_{name}_1"))
        out.append(_joint(f"closing_{name}_1_mount", "fixed", lower, f"closing_{name}_1",
                          xyz=(0, 0, g.lower_leg_joint)))
        out.append(_link(f"closing_{name}_2"))
        out.append(_joint(f"closing_{name}_2_mount", "fixed", fbl, f"closing_{name}_2",
                          xyz=(0, 0, g.segment_length)))
    # --- transmissions --------------------------------------------------------------------------
    for side in SIDES:
        for part in ("front", "back"):
            out.append(_transmission(f"{side}_motor_{part}", f"{side}_{part}_motor",
                                     tr.sagittal_gear_ratio, tr.sagittal_rotor_inertia))
        out.append(_transmission(f"{side}_hip_abduction", f"{side}_abduction_motor",
                                 tr.abduction_gear_ratio, tr.abduction_rotor_inertia))
    out.append("</robot>\n")
    return "".join(out)
