"""Closed-loop chewing: computed torque against a joint PD, from encoder angles only.

The plant is the constrained multibody model (Pinocchio tree, loop closures, HKP planes)
integrated by RK4 at the 1 kHz control rate. The controllers see only the six crank encoders
(17 bits); the computed-torque controller uses a model whose mandible is 10 % too light, the PD
has no model at all. Prints the incisor tracking error of each.

Run: ``python examples/closed_loop_simulation.py [--duration 0.8]``
"""

from __future__ import annotations

import argparse

import rapm_pin as rp
from rapm_pin import simulation


def main(duration: float = 0.8) -> dict:
    """Simulate ``duration`` s with both controllers; return the incisor RMS errors (m)."""
    mech = rp.load_mechanism()
    reference = rp.reference_trajectory(duration=duration)
    plant = simulation.Plant(mech)  # the true robot
    model = simulation.with_model_error(mech, mass=-0.10)  # what the controller believes
    encoders = simulation.Encoders(bits=17)  # 2*pi / 2**17 rad per count
    errors = {}
    for controller in (simulation.ComputedTorque(model), simulation.PDOnly()):
        result = simulation.simulate(plant, controller, reference, encoders=encoders)
        errors[controller.name] = result.tracking()["incisor_rms_m"]
        print(f"{controller.name:>16}: incisor RMS error {1e3 * errors[controller.name]:.4f} mm")
    return errors


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--duration", type=float, default=0.8, help="simulated seconds (default 0.8)"
    )
    main(parser.parse_args().duration)
