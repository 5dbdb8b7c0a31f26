"""Admissible ranges of the physical parameters: finite but absurd values are refused.

A configuration may describe hardware other than the paper's, so the ranges are not the
paper's values: each admits every motor, gear, spring, drive and wearer a knee orthosis could
have, and refuses what none could (an EPOS 24/5 delivers 10 A peak, not 1e12 A). The rule
behind each bound, in order of preference:

1. a physical limit — an efficiency is at most 1, a gear of an SEA reduces (N ≥ 1), a wearable
   device runs on safety extra-low voltage (≤ 60 V DC, IEC 61140), a knee's range and speed;
2. the wearer — Winter's anthropometry for 10–300 kg (the body-mass range of
   :class:`~kneesea.model.leg.BodyParams`), human knee moments (≤ 2 N m/kg in running,
   Kirtley's 0.365 N m/kg in walking);
3. otherwise, about 30 times (one and a half decades) the paper's or the datasheet's value of
   :mod:`kneesea.model.params` in the direction that can be absurd, rounded up to a decade.

Each :class:`~kneesea.model.validation.Range` carries a short ``why`` that the error message
quotes; ``docs/design.md`` ("Admissible ranges") has the table of all of them, checked against
this module by the tests.

Examples
--------
>>> from kneesea.model.params import epos_24_5
>>> import dataclasses
>>> dataclasses.replace(epos_24_5(), peak_current_a=1e12)
Traceback (most recent call last):
...
kneesea.model.validation.ParameterError: DriveParams.peak_current_a = 1000000000000.0 is not allowed: must lie in (0, 100] (10 × the EPOS 24/5's 10 A peak)
"""

from __future__ import annotations

import math

from kneesea.model.validation import Range

__all__ = [
    "ACTUATOR_MASS_KG",
    "BACKLASH_RAD",
    "BANDWIDTH_HZ",
    "CURRENT_A",
    "CURRENT_LOOP_RATE_HZ",
    "DESIGN_TORQUE_NM",
    "EQUIVALENT_INERTIA_KG_M2",
    "FREQUENCY_GRID_HZ",
    "GEAR_COULOMB_NM",
    "GEAR_DAMPING_NM_S_PER_RAD",
    "GEAR_RATIO",
    "GEAR_WHEEL_INERTIA_KG_M2",
    "KNEE_ANGLE_RAD",
    "KNEE_DAMPING_NM_S_PER_RAD",
    "KNEE_STIFFNESS_NM_PER_RAD",
    "KNEE_VELOCITY_RAD_S",
    "LEG_COM_DISTANCE_M",
    "LEG_INERTIA_KG_M2",
    "LEG_MASS_KG",
    "MESH_SIZE_M",
    "MOTOR_COULOMB_NM",
    "MOTOR_DAMPING_NM_S_PER_RAD",
    "MOTOR_INDUCTANCE_H",
    "MOTOR_INERTIA_KG_M2",
    "MOTOR_RESISTANCE_OHM",
    "MOTOR_SPEED_RAD_S",
    "MOTOR_TORQUE_CONSTANT_NM_PER_A",
    "MOTOR_TORQUE_NM",
    "PEAK_MOMENT_NM_PER_KG",
    "PEAK_POWER_W_PER_KG",
    "SPRING_INERTIA_KG_M2",
    "SPRING_LENGTH_M",
    "SPRING_MASS_KG",
    "SPRING_STIFFNESS_NM_PER_RAD",
    "SPRING_STRESS_PA",
    "SPRING_THICKNESS_M",
    "VELOCITY_KI_A_PER_RAD",
    "VELOCITY_KP_A_S_PER_RAD",
    "VOLTAGE_V",
    "WORM_INERTIA_KG_M2",
]

# Motor (the paper's: maxon RE 40 148866, see kneesea.model.params.maxon_re40)
MOTOR_TORQUE_CONSTANT_NM_PER_A = Range(0.0, 1.0, low_open=True, why="30 × the RE 40's 0.03")
MOTOR_TORQUE_NM = Range(0.0, 10.0, low_open=True, why="50 × the RE 40's 0.181 N m")
MOTOR_SPEED_RAD_S = Range(0.0, 10_000.0, low_open=True, why="95 000 rpm; the RE 40: 8200")
MOTOR_INERTIA_KG_M2 = Range(0.0, 1e-3, low_open=True, why="70 × the RE 40's 142 g cm²")
WORM_INERTIA_KG_M2 = Range(0.0, 1e-3, why="70 × the RE 40's rotor, 150 × the paper's worm")
MOTOR_RESISTANCE_OHM = Range(0.0, 100.0, low_open=True, why="300 × the RE 40's 0.299 Ω")
MOTOR_INDUCTANCE_H = Range(0.0, 0.1, low_open=True, why="1000 × the RE 40's 0.082 mH")
VOLTAGE_V = Range(0.0, 60.0, low_open=True, why="safety extra-low voltage of a wearable device")
MOTOR_DAMPING_NM_S_PER_RAD = Range(0.0, 1e-3, why="gives 22 N m s/rad through a 150:1 gear")
MOTOR_COULOMB_NM = Range(0.0, 1.0, why="5 × the RE 40's continuous torque")

# Gear (HPC M1-150 worm gear, kneesea.model.params.worm_gear_150)
GEAR_RATIO = Range(1.0, 5000.0, why="a reduction; 30 × the paper's 150")
BACKLASH_RAD = Range(0.0, 0.1, why="±5.7°; the paper: ±0.0044 rad")
GEAR_WHEEL_INERTIA_KG_M2 = Range(0.0, 1.0, why="twice the paper's whole J_eq of 0.47")
GEAR_DAMPING_NM_S_PER_RAD = Range(0.0, 1000.0, why="17 × the paper's B_eq of 60")
EQUIVALENT_INERTIA_KG_M2 = Range(0.0, 10.0, low_open=True, why="20 × Table 3's J_eq of 0.47")
GEAR_COULOMB_NM = Range(0.0, 50.0, why="twice the drivetrain's 27 N m continuous torque")

# Spring (Tables 1-3)
SPRING_STIFFNESS_NM_PER_RAD = Range(0.0, 10_000.0, low_open=True, why="50 × the paper's 200")
SPRING_STRESS_PA = Range(0.0, 5e9, low_open=True, why="twice the strength of the hardest steel")
SPRING_THICKNESS_M = Range(1e-4, 0.1, why="0.1-100 mm; the paper's 6-8 mm")
SPRING_LENGTH_M = Range(1e-4, 0.5, why="0.1 mm-0.5 m; the paper's R1 is 62.5 mm")
MESH_SIZE_M = Range(5e-5, 0.05, why="7 × finer than the finest convergence mesh, 0.35 mm")
SPRING_MASS_KG = Range(0.0, 10.0, low_open=True, why="four times the whole actuator's 2.5 kg limit")
SPRING_INERTIA_KG_M2 = Range(0.0, 0.1, why="130 × the paper's 7.5e-4 kg m²")

# Drive (maxon EPOS 24/5 and its velocity loop, kneesea.model.params.epos_24_5, Table 3)
CURRENT_A = Range(0.0, 100.0, low_open=True, why="10 × the EPOS 24/5's 10 A peak")
CURRENT_LOOP_RATE_HZ = Range(0.0, 1e6, low_open=True, why="100 × the EPOS 24/5's 10 kHz")
VELOCITY_KP_A_S_PER_RAD = Range(0.0, 1000.0, low_open=True, why="80 × Table 3's 11.9")
VELOCITY_KI_A_PER_RAD = Range(0.0, 1000.0, why="840 × Table 3's 1.19")

# The wearer's shank and foot (Winter's anthropometry at 300 kg, 2.5 m: 18 kg, 0.37 m, 2.8 kg m²)
LEG_MASS_KG = Range(0.0, 30.0, low_open=True, why="shank and foot of a 300 kg person: 18 kg")
LEG_COM_DISTANCE_M = Range(0.0, 1.0, low_open=True, why="shank of a 2.5 m person: 0.62 m")
LEG_INERTIA_KG_M2 = Range(0.0, 10.0, low_open=True, why="a 300 kg, 2.5 m person: 2.8 kg m²")
KNEE_DAMPING_NM_S_PER_RAD = Range(0.0, 100.0, why="7 × the paper's largest b_v of 15")
KNEE_STIFFNESS_NM_PER_RAD = Range(0.0, 1000.0, why="5 × the trajectory mode's 200 N m/rad")
KNEE_ANGLE_RAD = Range(-math.pi, math.pi, why="one turn of the knee axis")

# Requirements and selection (sections 2-3)
PEAK_MOMENT_NM_PER_KG = Range(0.0, 5.0, low_open=True, why="2.5 × a running knee's 2 N m/kg")
PEAK_POWER_W_PER_KG = Range(0.0, 50.0, low_open=True, why="a sprinting knee: about 20 W/kg")
DESIGN_TORQUE_NM = Range(0.01, 1000.0, why="0.3 N m is the output's torque resolution")
KNEE_VELOCITY_RAD_S = Range(0.01, 50.0, why="3 times a sprinting knee's 17 rad/s")
ACTUATOR_MASS_KG = Range(0.0, 100.0, low_open=True, why="40 × the paper's 2.5 kg limit")
BANDWIDTH_HZ = Range(0.0, 1000.0, low_open=True, why="200 × the paper's 5 Hz")
FREQUENCY_GRID_HZ = Range(1e-6, 1e6, why="twelve decades about the paper's 0.01-100 Hz")
