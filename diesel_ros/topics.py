"""Topic names and the signal each carries (INTERFACE.md): one place for both.

Signals are named by their topic's last component, so ``speed`` travels on
``/engine/speed``. Core code speaks signal names; only nodes and bags speak topics.
"""

from __future__ import annotations

PUMP_POSITION = "/engine/pump_position"
SPEED = "/engine/speed"
INTAKE_PRESSURE = "/engine/intake_pressure"
AIRFLOW = "/engine/airflow"
FUEL_FLOW = "/engine/fuel_flow"
OPACITY = "/engine/opacity"
REFERENCE_SPEED = "/reference/speed"
REFERENCE_OPACITY = "/reference/opacity"
#: std_msgs/Float64: the pump position the engine actually applied over each sample (the
#: controller's command, the held one, or the limp-home governor's while it is stale).
APPLIED_PUMP_POSITION = "/engine/applied_pump_position"
CLOCK = "/clock"
#: std_msgs/Int64: sim time (ns) of the newest sample the recorder holds completely;
#: a lockstep engine with ``wait_for_recorder`` advances only past acknowledged samples.
RECORDER_ACK = "/recorder/ack"
#: std_msgs/Int64, cumulative, realtime engine only (once a second and on change): commands
#: sent during sample k but taken after k's tick (k went on with the held command) ...
LATE_COMMANDS = "/engine/diagnostics/late_commands"
#: ... ticks that found no command sent during their sample (late, sent only after the
#: next /clock by a lagging driver, or never sent) ...
UNANSWERED_SAMPLES = "/engine/diagnostics/unanswered_samples"
#: ... times the command watchdog handed the pump to the limp-home governor ...
STALE_EPISODES = "/engine/diagnostics/stale_episodes"
#: ... and timer ticks more than one period late.
OVERRUNS = "/engine/diagnostics/overruns"
#: The engine's diagnostic topics, in that order.
ENGINE_DIAGNOSTICS: tuple[str, ...] = (LATE_COMMANDS, UNANSWERED_SAMPLES, STALE_EPISODES,
                                       OVERRUNS)

#: Engine output topics in publication order (pump position is the input).
ENGINE_OUTPUTS: tuple[str, ...] = (SPEED, INTAKE_PRESSURE, AIRFLOW, FUEL_FLOW, OPACITY)

#: What a model-based controller (NN_U, the NMPC) reads each sample: the engine outputs
#: the identified model needs, and the references R_ref(k+1) and Op_ref(k+d).
MODEL_CONTROLLER_INPUTS: tuple[str, ...] = (SPEED, INTAKE_PRESSURE, AIRFLOW, OPACITY,
                                            REFERENCE_SPEED, REFERENCE_OPACITY)

#: Topic -> signal name used by the ROS-free core (``/engine/speed`` -> ``speed``).
SIGNAL_OF_TOPIC: dict[str, str] = {
    PUMP_POSITION: "pump_position",
    APPLIED_PUMP_POSITION: "applied_pump_position",
    SPEED: "speed",
    INTAKE_PRESSURE: "intake_pressure",
    AIRFLOW: "airflow",
    FUEL_FLOW: "fuel_flow",
    OPACITY: "opacity",
    REFERENCE_SPEED: "reference_speed",
    REFERENCE_OPACITY: "reference_opacity",
}
TOPIC_OF_SIGNAL: dict[str, str] = {v: k for k, v in SIGNAL_OF_TOPIC.items()}
