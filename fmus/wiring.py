"""The study's wiring, in one table: slots, what each controller measures and drives, the connections, the
plant's load codes and the plant signals a run records. Pure data, no imports: the SSP writer (fmus/ssp.py), the
case runner, the monolithic reference, the scenarios and the slot fillings all read it (docs/contracts.md).

Every controller FMU reads one local measurement ``u`` (a plant deviation output) and drives one plant input
with ``y``; the two contributions to mB are summed inside the plant (a summing input pair).
"""

EVENT_TIME = 1.0
"""Time of every scenario's disturbance (s)."""

STOP_TIME = EVENT_TIME + 15.0
"""Stop time of every scenario and SSP file (s): 15 s after the disturbance, the paper's window."""

PLANT = "plant"
"""Instance name of the plant FMU."""

SLOTS = ("kpe2", "kvdc", "damping")
"""Controller slots (instance names), in drawing and table order (controllers.definitions.SLOTS, equal)."""

MEASUREMENT = {"kpe2": "dPe2", "kvdc": "dVdc", "damping": "dw"}
"""Plant output each controller reads into its ``u`` (pu deviations from the operating point)."""

ACTUATOR = {"kpe2": "dmB_kpe2", "kvdc": "ddeltaE", "damping": "dmB_damping"}
"""Plant input each controller's ``y`` drives (pu for mB, rad for deltaE)."""

PLANT_INPUTS = ("mE", "deltaE", "mB", "deltaB")
"""The plant's control input vector u, in order (pu, rad, pu, rad)."""

ACTUATED = {"kpe2": "mB", "kvdc": "deltaE", "damping": "mB"}
"""Which element of :data:`PLANT_INPUTS` each slot's actuator adds to."""

CONNECTIONS = tuple(c for slot in SLOTS for c in ((PLANT, MEASUREMENT[slot], slot, "u"),
                                                   (slot, "y", PLANT, ACTUATOR[slot])))
"""Connections of the closed loop: (start element, start connector, end element, end connector)."""

LOAD_CODES = {"nominal": 0, "heavy": 1, "very-heavy": 2}
"""Values of the plant FMU's ``load`` parameter for the paper's loadings (Table 2); 3 is the custom loading."""

CUSTOM_LOAD = 3
"""``load`` value that selects the custom loading given by the parameters P, Q, Vt0 (pu)."""

PLANT_SIGNALS = ("plant.Pe2", "plant.dPe2", "plant.Vdc", "plant.dVdc", "plant.dw", "plant.delta", "plant.Vt",
                 "plant.Pe")
"""Plant outputs every case records (pu, rad), in results.csv column order, before the controllers' ``y``."""
