"""The CiA 402 drive profile as this project uses it: cyclic synchronous torque (CST, mode 10).

Object indices, the PDO layout the master configures, the controlword commands and statusword
patterns, and the drive state machine (power drive system, CiA 402 part 2). The statusword patterns,
the controlword commands and the transition table are canopen's (canopen.profiles.p402.State402);
what canopen leaves to a drive is here: decoding a controlword into its command (CiA 402 table of
device control commands) and the transitions a drive makes on its own. Pure data and logic: no
bus, no clock."""

from __future__ import annotations

import enum
from pathlib import Path

from canopen.profiles.p402 import State402

EDS_PATH = Path(__file__).parent / "data" / "virtual_cia402_drive.eds"

# --- object dictionary (CiA 301 communication objects, CiA 402 profile objects) ----------------
CYCLE_PERIOD = 0x1006  # UNSIGNED32, us
HEARTBEAT_PRODUCER = 0x1017  # UNSIGNED16, ms
SIMULATION_START_TIME = 0x2000  # REAL64, s: manufacturer object of the virtual drive
CONTROLWORD = 0x6040  # UNSIGNED16
STATUSWORD = 0x6041  # UNSIGNED16
MODES_OF_OPERATION = 0x6060  # INTEGER8
MODES_OF_OPERATION_DISPLAY = 0x6061  # INTEGER8
POSITION_ACTUAL = 0x6064  # INTEGER32, counts
VELOCITY_ACTUAL = 0x606C  # INTEGER32, velocity units
TARGET_TORQUE = 0x6071  # INTEGER16, per mille of rated torque
MAX_TORQUE = 0x6072  # UNSIGNED16, per mille of rated torque
RATED_TORQUE = 0x6076  # UNSIGNED32, mN m
TORQUE_ACTUAL = 0x6077  # INTEGER16, per mille of rated torque
SUPPORTED_DRIVE_MODES = 0x6502  # UNSIGNED32, bit 9 = CST

MODE_CST = 10
SUPPORTED_CST = 1 << 9

# --- PDO layout (what the master maps at start-up; 12 bytes of state need two TPDOs) ----------
# PDO number -> mapped objects in order. Transmission type 1: TPDOs on every SYNC.
TPDO_LAYOUT = {1: (POSITION_ACTUAL, VELOCITY_ACTUAL), 2: (STATUSWORD, TORQUE_ACTUAL)}
RPDO_LAYOUT = {1: (CONTROLWORD, TARGET_TORQUE)}
TPDO_TRANSMISSION_EVERY_SYNC = 1
# [pdo] status = "on_change" (bridge.cia402.config.PdoMapping): TPDO2 the statusword alone, event-driven
# (CiA 301 transmission type 255, manufacturer specific: here "on change", within its inhibit time
# 0x1801:03, in 100 us, and again after its event timer 0x1801:05, in ms)
STATUS_TPDO = 2
TPDO_LAYOUT_STATUS_ON_CHANGE = {1: (POSITION_ACTUAL, VELOCITY_ACTUAL), STATUS_TPDO: (STATUSWORD,)}
TPDO_TRANSMISSION_EVENT = 255
EVENT_TRANSMISSIONS = (254, 255)  # CiA 301: event-driven (manufacturer specific, device profile specific)
TPDO_COMMUNICATION = 0x1800  # + PDO number - 1: the TPDO communication records
COM_INHIBIT_TIME, COM_EVENT_TIMER = 3, 5  # their subindices
# RPDO transmission type by actuation timing: synchronous RPDOs are taken over at the next SYNC
# (the torque acts from t_k+1), asynchronous ones at once (the torque acts over [t_k, t_k+1]).
RPDO_TRANSMISSION = {"next_period": 1, "immediate": 255}
ACTUATION_BY_RPDO_TRANSMISSION = {1: "next_period", 255: "immediate"}


def tpdo_layout(on_change_status: bool) -> dict[int, tuple[int, ...]]:
    """TPDO number -> mapped objects, per the drive file's [pdo] status."""
    return TPDO_LAYOUT_STATUS_ON_CHANGE if on_change_status else TPDO_LAYOUT

# --- EMCY error codes (CiA 301) ----------------------------------------------------------------
EMCY_ERROR_RESET = 0x0000  # "error reset or no error": sent when a fault is reset
EMCY_SOFTWARE = 0x6100  # "internal software": the plant FMU failed, or the drive software did
EMCY_PARAMETER = 0x6320  # "parameter error": here, enabling without a usable cycle period 0x1006
EMCY_COMMUNICATION = 0x8100  # "communication - generic": here, SYNC lost
EMCY_RPDO_TIMEOUT = 0x8250
ERROR_REGISTER_GENERIC = 0x01  # 0x1001 bit 0
ERROR_REGISTER_COMMUNICATION = 0x11  # generic error + communication error (0x1001)


def error_register(emcy_code: int) -> int:
    """0x1001 while the error emcy_code is active (CiA 301: bit 4 for communication errors 0x8xxx)."""
    return ERROR_REGISTER_COMMUNICATION if emcy_code & 0xF000 == 0x8000 else ERROR_REGISTER_GENERIC

# --- controlword commands (bits 0-3 and 7), canopen's values ----------------------------------
CW_SHUTDOWN = State402.CW_SHUTDOWN  # 0x06
CW_SWITCH_ON = State402.CW_SWITCH_ON  # 0x07
CW_DISABLE_OPERATION = State402.CW_SWITCH_ON  # 0x07, from operation enabled
CW_ENABLE_OPERATION = State402.CW_OPERATION_ENABLED  # 0x0F
CW_DISABLE_VOLTAGE = State402.CW_DISABLE_VOLTAGE  # 0x00
CW_QUICK_STOP = State402.CW_QUICK_STOP  # 0x02
CW_FAULT_RESET = State402.CW_SWITCH_ON_DISABLED  # 0x80, bit 7 rising

# controlword -> command: (mask, pattern, command), the first match wins (CiA 402 part 2)
_COMMANDS = ((0x87, 0x06, CW_SHUTDOWN), (0x8F, 0x07, CW_SWITCH_ON), (0x8F, 0x0F, CW_ENABLE_OPERATION),
             (0x82, 0x00, CW_DISABLE_VOLTAGE), (0x86, 0x02, CW_QUICK_STOP))

# --- statusword --------------------------------------------------------------------------------
SW_FAULT = 1 << 3
SW_VOLTAGE_ENABLED = 1 << 4
SW_REMOTE = 1 << 9
SW_INTERNAL_LIMIT = 1 << 11  # the target torque was clamped to the max torque
# CST: "drive follows the command value" (0 = target torque ignored, 1 = target torque is the
# input of the torque control), operation mode specific; bits 10 and 13 are reserved in CST
SW_FOLLOWS_TARGET = 1 << 12


class State(enum.Enum):
    NOT_READY_TO_SWITCH_ON = "not ready to switch on"
    SWITCH_ON_DISABLED = "switch on disabled"
    READY_TO_SWITCH_ON = "ready to switch on"
    SWITCHED_ON = "switched on"
    OPERATION_ENABLED = "operation enabled"
    QUICK_STOP_ACTIVE = "quick stop active"
    FAULT_REACTION_ACTIVE = "fault reaction active"
    FAULT = "fault"
    UNKNOWN = "unknown"


def _state(canopen_name: str) -> State:
    return State[canopen_name.replace(" ", "_")]


# state -> (mask, pattern) of the statusword's bits 0-3, 5, 6
_PATTERNS = {_state(name): mask_pattern for name, mask_pattern in State402.SW_MASK.items()}
_POWERED = (State.READY_TO_SWITCH_ON, State.SWITCHED_ON, State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE)
# the transitions a command makes: (state, command) -> next state. canopen's table also lists the
# automatic ones (0, 1, 14: from START, NOT READY TO SWITCH ON, FAULT REACTION ACTIVE), which a
# drive makes on its own, not on a command
_AUTOMATIC_FROM = ("START", "NOT READY TO SWITCH ON", "FAULT REACTION ACTIVE")
_NEXT = {(_state(old), command): _state(new) for (old, new), command in State402.TRANSITIONTABLE.items()
         if old not in _AUTOMATIC_FROM}
OPERATION_ENABLED_MASK, OPERATION_ENABLED_PATTERN = State402.SW_MASK["OPERATION ENABLED"]


def state_from_statusword(statusword: int) -> State:
    for state, (mask, pattern) in _PATTERNS.items():
        if statusword & mask == pattern:
            return state
    return State.UNKNOWN


def command_of(cw: int) -> int | None:
    """The device control command a controlword gives (bit 7, fault reset, aside), or None."""
    for mask, pattern, command in _COMMANDS:
        if cw & mask == pattern:
            return command
    return None


ENABLE_MASK, ENABLE_PATTERN, _ = _COMMANDS[2]  # the hot paths inline is_enable_operation with these


def is_enable_operation(cw: int) -> bool:
    """The hot path's check, once per RPDO (command_of tells the other commands)."""
    return cw & ENABLE_MASK == ENABLE_PATTERN


class DriveStateMachine:
    """One drive's CiA 402 state machine. Torque is produced only in OPERATION_ENABLED.

    A fault goes straight to FAULT (the fault reaction of a torque drive is "torque off", which
    takes no time here); only a rising edge of controlword bit 7 leaves it (transition 15)."""

    def __init__(self) -> None:
        self.state = State.SWITCH_ON_DISABLED  # where a drive is after its initialisation
        self._last_controlword = 0
        self.fault_code = 0  # EMCY code of the active fault, 0 for none

    @property
    def torque_enabled(self) -> bool:
        return self.state is State.OPERATION_ENABLED

    def fault(self, code: int) -> None:
        self.state = State.FAULT
        self.fault_code = code

    def on_controlword(self, cw: int) -> None:
        state = self.state
        if state is _OPERATION_ENABLED and cw & ENABLE_MASK == ENABLE_PATTERN:
            self._last_controlword = cw  # the cyclic case, once per RPDO: no transition
            return
        rising_reset = cw & CW_FAULT_RESET and not self._last_controlword & CW_FAULT_RESET
        self._last_controlword = cw
        if state is State.FAULT:
            if rising_reset:
                self.state, self.fault_code = _NEXT[(State.FAULT, CW_FAULT_RESET)], 0
            return
        if cw & CW_FAULT_RESET:
            return  # bit 7 set outside FAULT: no device control command
        command = command_of(cw)
        if state is State.READY_TO_SWITCH_ON and command == CW_ENABLE_OPERATION:
            self.state = State.OPERATION_ENABLED  # transitions 3 + 4 in one command
            return
        if command == CW_QUICK_STOP and state in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON):
            command = CW_DISABLE_VOLTAGE  # transitions 7 and 10 take either command
        self.state = _NEXT.get((state, command), state)

    def statusword(self, internal_limit: bool = False, follows_target: bool = False) -> int:
        """follows_target: the drive runs CST, which in OPERATION ENABLED takes the target torque (bit 12)."""
        word = (CST_STATUSWORD if follows_target else _STATUSWORD)[self.state]
        return word | SW_INTERNAL_LIMIT if internal_limit else word


_OPERATION_ENABLED = State.OPERATION_ENABLED
_STATUSWORD = {state: pattern | SW_REMOTE | (SW_VOLTAGE_ENABLED if state in _POWERED else 0)
               for state, (_, pattern) in _PATTERNS.items()}
# a CST drive's statusword by state (internal limit bit 11 apart): the per-SYNC table of statusword()
CST_STATUSWORD = {state: word | SW_FOLLOWS_TARGET if state is State.OPERATION_ENABLED else word
                  for state, word in _STATUSWORD.items()}


def is_operation_enabled(statusword: int) -> bool:
    """The hot path's check (state_from_statusword tells the state when it is not)."""
    return statusword & OPERATION_ENABLED_MASK == OPERATION_ENABLED_PATTERN
