"""The hardware-in-the-loop bench: emulators, the controller harness, clocks, faults, runs.

Data flow (one module per concept)::

    vision.VisionEmulator --SCI bytes--> harness.Harness --RS485 Modbus--> plant.PlantEmulator
                                            ^                                   |
                                            +------------ CAN JointState -------+

* :mod:`.drive_model` -- the drives' response (rate limit, first-order lag, encoder).
* :mod:`.plant` -- 7 drives: Modbus commands in, CAN state out (``lce-bench plant``).
* :mod:`.vision` -- the camera PC: scenario trajectories as SCI packets (``lce-bench vision``).
* :mod:`.estimator` -- object/obstacle velocities from position differences (Remark 2).
* :mod:`.watchdog` -- stale / missing feedback or vision -> the core's hold input.
* :mod:`.harness` -- the controller side: decode, estimate, step the core, command.
* :mod:`.clock` -- lockstep and realtime clocks, loop timing statistics.
* :mod:`.sync` -- lockstep SYNC/ACK frames for emulators in separate processes.
* :mod:`.lateness` -- how late emulator processes on the wall clock put their data out.
* :mod:`.faults` -- fault profiles and injectors.
* :mod:`.canlog` -- candump ``.log`` writer.
* :mod:`.run` -- ``lce-bench run``: start everything, run, stop, write the run folder.
* :mod:`.report` -- the bench part of the run folder.
"""
