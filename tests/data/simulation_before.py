"""How ``simulation_before.npz`` was made.

Run at commit fc77082 (before issue 12: the Pinocchio plant and the Python online controller)
from the repository root with ``PYTHONPATH=src``.

Noise and quantisation off (ideal sensing): the closed-loop motion, torques and HKP forces of
0.3 s of computed torque with a perfect model. With them on (17-bit encoders, 2e-5 rad noise,
seed 1, +10 % mandible mass in the controller): the tracking figures.
"""

import numpy as np

import rapm_pin as rp
from rapm_pin import simulation as S

mech = rp.load_mechanism()
plant = S.Plant(mech)
ref = rp.reference_trajectory(duration=0.3)
a = S.simulate(plant, S.ComputedTorque(mech), ref)
enc = S.Encoders(bits=17, sigma=2e-5, seed=1)
b = S.simulate(plant, S.ComputedTorque(S.with_model_error(mech, 0.10)), ref, encoders=enc)
tb = b.tracking()
np.savez(
    "tests/data/simulation_before.npz",
    x=a.x,
    tau=a.tau,
    hkp_force=a.hkp_force,
    incisor=a.incisor,
    noisy_q_rms=np.array(tb["q_rms"]),
    noisy_q_max=np.array(tb["q_max"]),
    noisy_incisor_rms_m=tb["incisor_rms_m"],
    noisy_incisor_max_m=tb["incisor_max_m"],
)
