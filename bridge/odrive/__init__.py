"""ODrive axes in torque control over CANSimple (firmware 0.6): the second drive protocol.

    cansimple  arbitration ids, commands, payloads, axis states and errors (with their sources)
    config     its part of the drive file ([timing], per joint node id, gear, direction, limits)
    codec      SI units <-> float32 motor turns, turns/s and motor N m: the only place scaling happens
    master     controller side: the HardwareInterface over the bus (checks: its watchdogs and
               plausibility checks)
    drive      plant side: the virtual axes around one plant FMU, with ODrive's watchdog and errors
    dbc        the DBC of a setup's frames; data/ holds ODrive's published DBC it is checked against

PROTOCOL is what bridge.protocols hands out for `protocol = "odrive"`."""

from __future__ import annotations

from bridge.odrive import config as _config


class OdriveProtocol:
    name = "odrive"
    config_keys = _config.CONFIG_KEYS
    joint_keys = _config.JOINT_KEYS
    file_records = (("[timing]", _config.OdriveTiming), ("[[joints]]", _config.OdriveJoint))

    def read_config(self, common, root, joints):
        return _config.read_config(common, root, joints)

    def codec(self, config, torque_limit_nm=()):
        from bridge.odrive.codec import OdriveCodec

        return OdriveCodec(config.joints, torque_limit_nm)

    def master(self, bus, config, period_s, *, actuation, mode, torque_limit_nm=(), diagnostics=None, events=None,
               startup_timeout_s=10.0, bus_name=""):
        from bridge.odrive.master import OdriveMaster

        return OdriveMaster(bus, config, period_s, actuation, mode, torque_limit_nm=torque_limit_nm,
                            diagnostics=diagnostics, events=events, startup_timeout_s=startup_timeout_s,
                            bus_name=bus_name)

    def virtual_drives(self, bus, plant, config, measurement, mode):
        from bridge.odrive.drive import VirtualDrives

        return VirtualDrives(bus, plant, config, measurement, mode)

    def cycle_frame_lengths(self, config):
        from bridge.odrive.master import cycle_frame_lengths

        return cycle_frame_lengths(config)

    def database(self, config):
        from bridge.odrive.dbc import database_for

        return database_for(config)


PROTOCOL = OdriveProtocol()
