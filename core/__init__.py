"""The core every transport and application shares, knowing no drive protocol and no joint count:

    hardware     JointSample, SafeStop, the HardwareInterface a controller runs against, the direct
                 (in-process FMU) implementation
    spec         typed reading of TOML tables; errors that name file, key and problem
    scenario     scenario files: what a run is made of, read and checked before anything runs
    plant_setup  a scenario's [plant] onto the plant FMU, checked against what that FMU offers
    references   reference trajectories from scenario tables or CSV files
    measurement  the path from the plant's true state to what the controller sees (noise, quantization)
    loop         the fixed-period run loop: read, step the controller, write, record
    events       what happened in a run, when, how serious
    trace        every signal at every period
    metrics      IAE, ITAE, ISV and the rest, per joint
"""
