"""The interconnected model of eq. (6): evaluation order, simulation, errors."""

from __future__ import annotations

import numpy as np
import pytest
from ident_synthetic import engine_record, known_engine_model, known_nnoe

from diesel_ros.identification import DieselEngineModel, IdentificationError, SubModel


def test_simulation_feeds_each_submodel_the_others_outputs():
    model = known_engine_model()
    assert model.order.index("airflow") > max(
        model.order.index("speed"), model.order.index("intake_pressure")
    )
    T = np.linspace(0.2, 0.8, 200)
    init = {n: np.zeros(3) for n in model.submodels}
    sim = model.simulate(T, init)
    assert set(sim) == {
        "pump_position",
        "speed",
        "intake_pressure",
        "airflow",
        "opacity",
        "fuel_flow",
    }
    # the speed sub-model alone, on the same input, gives the same speed
    speed_alone = model.submodels["speed"].net.simulate(T[:, None], np.zeros(3))
    np.testing.assert_allclose(sim["speed"], speed_alone, atol=1e-12)
    # the pressure sub-model run on the *simulated* speed gives the simulated pressure
    p_alone = model.submodels["intake_pressure"].net.simulate(sim["speed"][:, None], np.zeros(3))
    np.testing.assert_allclose(sim["intake_pressure"], p_alone, atol=1e-12)
    # the static airflow map at sample k reads speed(k) and pressure(k)
    af = model.submodels["airflow"].net
    k = 120
    phi = np.array([sim["speed"][k], sim["intake_pressure"][k]])
    assert sim["airflow"][k] == pytest.approx(af.predict_step(phi))
    assert model.delay == 3 and model.max_lag == 3


def test_bad_configurations_are_refused():
    with pytest.raises(IdentificationError, match="unknown signal"):
        SubModel("torque", ("pump_position",), known_nnoe())
    with pytest.raises(IdentificationError, match="input names"):
        SubModel("speed", ("pump_position", "airflow"), known_nnoe())
    with pytest.raises(IdentificationError, match="no sub-model produces"):
        DieselEngineModel([SubModel("intake_pressure", ("speed",), known_nnoe())], 0.1)
    loop = [
        SubModel("speed", ("intake_pressure",), known_nnoe(1, (1,), (0,))),
        SubModel("intake_pressure", ("speed",), known_nnoe(1, (1,), (0,))),
    ]
    with pytest.raises(IdentificationError, match="lag 0"):
        DieselEngineModel(loop, 0.1)


def test_bad_simulation_inputs_are_refused():
    model = known_engine_model()
    rec = engine_record(model, 50, seed=0)
    init = {n: rec[n][:3] for n in model.submodels}
    with pytest.raises(IdentificationError, match="NaN"):
        model.simulate(np.full(50, np.nan), init)
    with pytest.raises(IdentificationError, match=r"initial\['speed'\]"):
        model.simulate(rec["pump_position"], {**init, "speed": [0.0]})
