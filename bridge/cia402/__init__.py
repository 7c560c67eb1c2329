"""CiA 402 drives in cyclic synchronous torque (CST) over CANopen: the project's first drive protocol.

    profile   objects, PDO layout, controlword/statusword, the drive state machine
    cob_ids   CiA 301 COB-IDs, counting of frames no handler took
    config    its part of the drive file (EDS, timings, node ids, scaling)
    codec     SI units <-> wire integers: the only place scaling and quantization happen
    pdo       the per-frame struct layout compiled from canopen's PDO maps
    master    controller side: the HardwareInterface over the bus (with startup, cyclic, event_status,
              watchdogs, plausibility)
    drive     plant side: the virtual drives around one plant FMU (with drive_nmt, drive_cycle,
              drive_events, drive_objects, drive_report)
    dbc       the DBC of a setup's frames; data/ holds the EDS and the shipped DBC

PROTOCOL is what bridge.protocols hands out for `protocol = "cia402"`. Modules that need python-can
or canopen are imported by the methods that use them: reading a drive file needs neither."""

from __future__ import annotations

from bridge.cia402 import config as _config


class Cia402Protocol:
    name = "cia402"
    config_keys = _config.CONFIG_KEYS
    joint_keys = _config.JOINT_KEYS
    file_records = (("[timing]", _config.Timing), ("[pdo]", _config.PdoMapping), ("[[joints]]", _config.JointDrive))

    def read_config(self, common, root, joints):
        return _config.read_config(common, root, joints)

    def codec(self, config, torque_limit_nm=()):
        from bridge.cia402.codec import Cia402Codec

        return Cia402Codec(config.joints, torque_limit_nm)

    def master(self, bus, config, period_s, *, actuation, mode, torque_limit_nm=(), diagnostics=None, events=None,
               startup_timeout_s=10.0, bus_name=""):
        from bridge.cia402.master import Cia402Master

        return Cia402Master(bus, config, period_s, actuation, mode, torque_limit_nm=torque_limit_nm,
                            diagnostics=diagnostics, events=events, startup_timeout_s=startup_timeout_s,
                            bus_name=bus_name)

    def virtual_drives(self, bus, plant, config, measurement, mode):
        from bridge.cia402.drive import VirtualDrives

        return VirtualDrives(bus, plant, config, measurement, mode)

    def cycle_frame_lengths(self, config):
        from bridge.cia402.pdo import cycle_frame_lengths

        return cycle_frame_lengths(config)

    def database(self, config):
        from bridge.cia402.dbc import database_for

        return database_for(config)


PROTOCOL = Cia402Protocol()
