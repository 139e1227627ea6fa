"""The native FMUs' two interfaces (Co-Simulation, Model Exchange) under FMI 2.0 and 3.0, as the modelDescription
declares them: every variable the standard lets an importer set in the Instantiated state (a non-constant
variable with initial exact or approx, or an input) is accepted there; a controller's states x[i] are calculated
(as the plant's states, which are outputs), so FMPy's validation passes and nothing declares a start value the FMU
refuses; an FMU state of one interface handed to an instance of the other is refused naming both interfaces; a
Model Exchange function on a Co-Simulation instance is an error (FMPy's FMU3Slave and simulate_fmu call none).
Real FMPy instances of the built FMUs, no mocks."""
from __future__ import annotations

import pytest

from fmus_for_tests.native import extracted

VERSIONS = ("2.0", "3.0")


def _names() -> list[str]:
    """Every native FMU of the available sets (the plant and each controller)."""
    from controllers.definitions import available_sets
    from fmus.native.build import native_components

    return sorted(native_components(available_sets()))


NAMES = _names()


class Instance:
    """An FMPy instance of a native FMU, ``me``: Model Exchange, else Co-Simulation; its log messages captured."""

    def __init__(self, name: str, version: str, me: bool):
        from fmpy.fmi1 import calloc, free

        self.md, unzip = extracted(name, version)
        self.version = version
        self.messages: list[str] = []

        def text(message):
            return message.decode(errors="replace") if message else ""

        if version == "2.0":
            from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
            from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

            self._logger = fmi2CallbackLoggerTYPE(lambda env, n, s, c, m: self.messages.append(text(m)))
            cb = fmi2CallbackFunctions()
            cb.logger = self._logger
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            self._cb = cb
            cls, face = (FMU2Model, self.md.modelExchange) if me else (FMU2Slave, self.md.coSimulation)
            self.fmu = cls(guid=self.md.guid, unzipDirectory=unzip, modelIdentifier=face.modelIdentifier,
                           instanceName=name)
            self.fmu.instantiate(callbacks=cb, loggingOn=True)
        else:
            from fmpy.fmi3 import FMU3Model, FMU3Slave

            cls, face = (FMU3Model, self.md.modelExchange) if me else (FMU3Slave, self.md.coSimulation)
            self.fmu = cls(guid=self.md.guid, unzipDirectory=unzip, modelIdentifier=face.modelIdentifier,
                           instanceName=name)
            self.fmu.instantiate(loggingOn=True, logMessage=lambda env, s, c, m: self.messages.append(text(m)))

    def set_start(self, v):
        """Set variable ``v`` to its declared start value (FMPy's setter of its type)."""
        value = {"Real": float, "Float64": float, "Integer": int, "Int32": int, "Boolean": lambda s: s in (
            True, "true", "1"), "String": str}[v.type](v.start)
        setter = {"Real": "setReal", "Float64": "setFloat64", "Integer": "setInteger", "Int32": "setInt32",
                  "Boolean": "setBoolean", "String": "setString"}[v.type]
        getattr(self.fmu, setter)([v.valueReference], [value])

    def start(self):
        if self.version == "2.0":
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()

    def get_state(self):
        return self.fmu.getFMUstate() if self.version == "2.0" else self.fmu.getFMUState()

    def set_state(self, state):
        return self.fmu.setFMUstate(state) if self.version == "2.0" else self.fmu.setFMUState(state)

    def free_state(self, state):
        return self.fmu.freeFMUstate(state) if self.version == "2.0" else self.fmu.freeFMUState(state)

    def free(self):
        self.fmu.freeInstance()


def _settable_in_instantiated(v) -> bool:
    """FMI 2.0 and 3.0: a variable may be set in the Instantiated state when it is not constant and has initial
    exact or approx, or is an input (the independent variable never)."""
    if v.causality == "independent" or v.variability == "constant":
        return False
    return v.causality == "input" or v.initial in ("exact", "approx")


@pytest.mark.parametrize("me", (False, True), ids=("cs", "me"))
@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", NAMES)
def test_every_variable_the_standard_lets_an_importer_set_is_accepted_in_instantiated_state(name, version, me):
    md, _ = extracted(name, version)
    settable = [v for v in md.modelVariables if _settable_in_instantiated(v)]
    assert any(v.causality == "parameter" for v in settable) and any(v.causality == "input" for v in settable)
    inst = Instance(name, version, me)
    try:
        for v in settable:
            inst.set_start(v)        # raises FMICallException (fmi2Error/fmi3Error) when refused
        inst.start()
    finally:
        inst.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_a_controllers_states_are_calculated_as_the_plants_are(version):
    from fmpy.validation import validate_fmu

    from fmus_for_tests.native import native_dir

    md, _ = extracted("upfc_pi_kpe2", version)
    states = [v for v in md.modelVariables if v.name.startswith("x[")]
    assert states
    assert {(v.causality, v.variability, v.initial, v.start) for v in states} == {
        ("local", "continuous", "calculated", None)}
    plant, _ = extracted("upfc_plant", version)
    assert {v.initial for v in plant.modelVariables if v.name in ("delta", "dw", "Eqp", "Efd", "Vdc")} == {
        "calculated"}
    assert validate_fmu(str(native_dir(version) / "upfc_pi_kpe2.fmu")) == []


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("from_me", (False, True), ids=("cs-to-me", "me-to-cs"))
def test_a_state_of_the_other_interface_is_refused_naming_both_interfaces(version, from_me):
    from fmpy.fmi1 import FMICallException

    source = Instance("upfc_pi_kpe2", version, me=from_me)
    target = Instance("upfc_pi_kpe2", version, me=not from_me)
    try:
        source.start()
        if not from_me:
            source.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)   # Step Mode
        state = source.get_state()
        target.start()
        with pytest.raises(FMICallException) as refused:
            target.set_state(state)
        assert refused.value.status == 3                                 # fmi2Error / fmi3Error
        theirs, mine = ("Model Exchange", "Co-Simulation") if from_me else ("Co-Simulation", "Model Exchange")
        reason = target.messages[-1]
        assert f"a {theirs} state, but this instance was instantiated for {mine}" in reason
        assert "out of range" not in reason
        source.free_state(state)
    finally:
        source.free()
        target.free()


@pytest.mark.parametrize("function", ("getNumberOfContinuousStates", "getNumberOfEventIndicators"))
def test_model_exchange_counts_are_refused_on_a_co_simulation_instance(function):
    """FMI 3.0 lists both as Model Exchange functions; FMPy's FMU3Slave and simulate_fmu call neither on a
    Co-Simulation instance (the Model Exchange instance answers them)."""
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Model

    cs = Instance("upfc_plant", "3.0", me=False)
    me = Instance("upfc_plant", "3.0", me=True)
    try:
        with pytest.raises(FMICallException) as refused:
            getattr(FMU3Model, function)(cs.fmu)
        assert refused.value.status == 3
        assert getattr(me.fmu, function)() == (5 if function == "getNumberOfContinuousStates" else 0)
    finally:
        cs.free()
        me.free()


def test_simulate_fmu_runs_fmi3_co_simulation_without_the_model_exchange_counts():
    from fmpy import simulate_fmu

    from fmus_for_tests.native import native_dir

    result = simulate_fmu(str(native_dir("3.0") / "upfc_pi_kpe2.fmu"), fmi_type="CoSimulation", stop_time=0.05,
                          output_interval=0.01, output=["y"])
    assert len(result) == 6
