"""MIT-mode drives (the mini-cheetah actuator's protocol: CubeMars AK, T-Motor, MyActuator, Robstride,
DAMIAO in MIT mode): one command per joint per period (position, velocity, kp, kd, feed-forward
torque in 8 bytes), one reply each (id, position, velocity, torque in 6), no SYNC, no watchdog in
most firmwares (the virtual drives have an optional one).

    config   its part of the drive file (master id, time-outs, plausibility, per joint the model's limits)
    codec    the wire format and its quantization (float_to_uint / uint_to_float), the special frames
    master   controller side: the HardwareInterface over the bus
    drive    plant side: the virtual drives around one plant FMU
    dbc      the DBC of a setup's frames; data/ holds the shipped one of mit_two_link.toml

PROTOCOL is what bridge.protocols hands out for `protocol = "mit"`. Modules that need python-can or
cantools are imported by the methods that use them: reading a drive file needs neither."""

from __future__ import annotations

from bridge.mit import config as _config


class MitProtocol:
    name = "mit"
    config_keys = _config.CONFIG_KEYS
    joint_keys = _config.JOINT_KEYS
    file_records = (("[timing]", _config.Timing), ("[plausibility]", _config.Plausibility),
                    ("[simulation]", _config.Simulation), ("[[joints]]", _config.MitJoint),
                    ("[joints.impedance]", _config.Impedance))

    def read_config(self, common, root, joints):
        return _config.read_config(common, root, joints)

    def codec(self, config, torque_limit_nm=()):
        from bridge.mit.codec import MitCodec

        if any(j.impedance is not None for j in config.joints):
            raise ValueError(f"{config.path}: the drives' impedance acts inside the drive: the direct loop "
                             "cannot apply it (the codec is for kp = kd = 0)")
        return MitCodec(config.joints, torque_limit_nm)

    def master(self, bus, config, period_s, *, actuation, mode, torque_limit_nm=(), diagnostics=None, events=None,
               startup_timeout_s=10.0, bus_name=""):
        from bridge.mit.master import MitMaster

        return MitMaster(bus, config, period_s, actuation, mode, torque_limit_nm=torque_limit_nm,
                         diagnostics=diagnostics, events=events, startup_timeout_s=startup_timeout_s,
                         bus_name=bus_name)

    def virtual_drives(self, bus, plant, config, measurement, mode):
        from bridge.mit.drive import VirtualDrives

        return VirtualDrives(bus, plant, config, measurement, mode)

    def cycle_frame_lengths(self, config):
        from bridge.mit.codec import cycle_frame_lengths

        return cycle_frame_lengths(len(config.joints))

    def database(self, config):
        from bridge.mit.dbc import database_for

        return database_for(config)


PROTOCOL = MitProtocol()
