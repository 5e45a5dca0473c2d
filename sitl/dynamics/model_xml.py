"""Generate the JSBSim aircraft XML of a quad-X from :class:`configs.vehicle.VehicleConfig`.

Everything is SI through ``unit=`` attributes. ``<function>`` results carry no unit in JSBSim (forces are lbf,
moments lbf*ft), so the conversion constants sit inside the functions, applied to SI intermediates in ``fcs/*``:

- ``fcs/motor-cmd-norm[i]`` (0..1, written by Python, PX4 quad-X order) -> clip 0..1 -> first-order lag
  (tau = motor_time_constant_s) -> ``fcs/motor-out-norm[i]`` -> ``fcs/thrust-N[i]`` = Tmax * out^2
  -> ``fcs/yaw-torque-Nm[i]`` = spin * km * thrust;
- one external force per rotor (BODY frame, direction -z, at the hub) and one external moment (BODY, +z);
- isotropic drag (DRAG axis, qbar * S * Cd) and linear rate damping (ROLL/PITCH/YAW axes);
- four STRUCTURE feet.

Structural frame of JSBSim: x aft, y right, z up, so a body FRD point (x, y, z) is at (-x, y, -z).
"""

from __future__ import annotations

from xml.sax.saxutils import escape

from configs.vehicle import VehicleConfig

N_TO_LBF = 0.22480894387096
NM_TO_LBFFT = 0.73756214927727
MOTOR_COUNT = 4


def _loc(tag_name: str, frd: tuple[float, float, float], unit: str = "M") -> str:
    x, y, z = frd
    name = f' name="{tag_name}"' if tag_name else ""
    return f'<location{name} unit="{unit}"><x>{-x:.9g}</x><y>{y:.9g}</y><z>{-z:.9g}</z></location>'


def aircraft_xml(v: VehicleConfig) -> str:
    """The complete ``<fdm_config>`` document for ``v`` (text)."""
    rotors = v.rotor_pos_frd_m
    spin = v.rotor_spin_ccw
    feet = v.foot_pos_frd_m
    c1 = 1.0 / v.motor_time_constant_s
    span = 2.0 * v.arm_length_m
    area = max(v.drag_area_m2, 1e-6)  # wing area also scales the drag function; must be > 0 for JSBSim
    origin = (0.0, 0.0, 0.0)
    out: list[str] = []
    w = out.append
    w('<?xml version="1.0"?>')
    w(f'<fdm_config name="{escape(v.name)}" version="2.0" release="ALPHA">')
    w("<fileheader><author>uav-active-perception</author>"
      f"<description>Quad-X generated from configs/vehicle/{escape(v.name)}.yaml</description></fileheader>")
    w("<metrics>")
    w(f'<wingarea unit="M2">{area:.9g}</wingarea><wingspan unit="M">{span:.9g}</wingspan>'
      f'<chord unit="M">{span:.9g}</chord>')
    w('<htailarea unit="M2">0</htailarea><htailarm unit="M">0</htailarm>'
      '<vtailarea unit="M2">0</vtailarea><vtailarm unit="M">0</vtailarm>')
    w(_loc("AERORP", origin) + _loc("EYEPOINT", origin) + _loc("VRP", origin))
    w("</metrics>")
    w("<mass_balance>")
    w(f'<ixx unit="KG*M2">{v.inertia_kgm2.xx:.9g}</ixx><iyy unit="KG*M2">{v.inertia_kgm2.yy:.9g}</iyy>'
      f'<izz unit="KG*M2">{v.inertia_kgm2.zz:.9g}</izz>'
      '<ixy unit="KG*M2">0</ixy><ixz unit="KG*M2">0</ixz><iyz unit="KG*M2">0</iyz>')
    w(f'<emptywt unit="KG">{v.mass_kg:.9g}</emptywt>' + _loc("CG", origin))
    w("</mass_balance>")
    w("<ground_reactions>")
    for i, p in enumerate(feet):
        w(f'<contact type="STRUCTURE" name="foot{i}">' + _loc("", tuple(p)) +
          f"<static_friction>{v.foot_static_friction:.9g}</static_friction>"
          f"<dynamic_friction>{v.foot_dynamic_friction:.9g}</dynamic_friction>"
          f'<spring_coeff unit="N/M">{v.foot_spring_npm:.9g}</spring_coeff>'
          f'<damping_coeff unit="N/M/SEC">{v.foot_damping_nspm:.9g}</damping_coeff>'
          "</contact>")
    w("</ground_reactions>")
    w('<system name="rotors">')
    for i in range(MOTOR_COUNT):
        w(f'<property value="0">fcs/motor-cmd-norm[{i}]</property>')
    for i in range(MOTOR_COUNT):
        w(f'<channel name="rotor{i}">')
        w(f'<pure_gain name="fcs/motor-cmd-clip[{i}]"><input>fcs/motor-cmd-norm[{i}]</input><gain>1</gain>'
          "<clipto><min>0</min><max>1</max></clipto></pure_gain>")
        w(f'<lag_filter name="fcs/motor-out-norm[{i}]"><input>fcs/motor-cmd-clip[{i}]</input>'
          f"<c1>{c1:.9g}</c1></lag_filter>")
        w(f'<fcs_function name="fcs/thrust-N[{i}]"><function><product><value>{v.motor_thrust_max_n:.9g}</value>'
          f"<property>fcs/motor-out-norm[{i}]</property><property>fcs/motor-out-norm[{i}]</property>"
          "</product></function></fcs_function>")
        w(f'<fcs_function name="fcs/yaw-torque-Nm[{i}]"><function><product>'
          f"<value>{spin[i] * v.yaw_torque_coeff_m:.9g}</value><property>fcs/thrust-N[{i}]</property>"
          "</product></function></fcs_function>")
        w("</channel>")
    w("</system>")
    w("<external_reactions>")
    for i in range(MOTOR_COUNT):
        w(f'<force name="rotor{i}" frame="BODY">' + _loc("", tuple(rotors[i])) +
          "<direction><x>0</x><y>0</y><z>-1</z></direction>"
          f"<function><product><value>{N_TO_LBF:.14g}</value><property>fcs/thrust-N[{i}]</property>"
          "</product></function></force>")
        w(f'<moment name="rotor{i}_yaw" frame="BODY"><direction><x>0</x><y>0</y><z>1</z></direction>'
          f"<function><product><value>{NM_TO_LBFFT:.14g}</value><property>fcs/yaw-torque-Nm[{i}]</property>"
          "</product></function></moment>")
    w("</external_reactions>")
    w("<aerodynamics>")
    w('<axis name="DRAG"><function name="aero/force/drag_isotropic"><product>'
      f"<property>aero/qbar-psf</property><property>metrics/Sw-sqft</property><value>{v.drag_coeff:.9g}</value>"
      "</product></function></axis>")
    for axis, rate in (("ROLL", "p"), ("PITCH", "q"), ("YAW", "r")):
        w(f'<axis name="{axis}"><function name="aero/moment/{rate}_damping"><product>'
          f"<value>{-v.rate_damping_nms * NM_TO_LBFFT:.9g}</value><property>velocities/{rate}-aero-rad_sec</property>"
          "</product></function></axis>")
    w("</aerodynamics>")
    w("</fdm_config>")
    return "\n".join(out) + "\n"
