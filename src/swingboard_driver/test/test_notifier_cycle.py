"""The canopen networks' receive threads (python-can Notifier) wait on the bus for at most
``sync_bus.NOTIFIER_CYCLE`` per read. The lockstep's start (``begin_lockstep``) stops both threads
of a sim_can stack (the master's and the emulated drive's) and has to wait for their read in
progress to return: with canopen's default cycle (1 s) simulated time started ~1 s after
activate in every bring-up, so ``wait_safety_ok`` took a constant ~1.4 s waiting for nothing."""
from swingboard_driver import sync_bus


def test_both_receive_threads_of_a_sim_can_stack_read_with_the_short_cycle_and_pause_for_lockstep(sim_bed):
    bed = sim_bed()
    networks = {"master": bed.stack.link.network, "emulated drive": bed.stack.emulator.network}
    for name, network in networks.items():
        assert network.notifier is not None, name
        assert network.notifier.timeout == sync_bus.NOTIFIER_CYCLE, (name, network.notifier.timeout)
    assert sync_bus.NOTIFIER_CYCLE <= 0.05
    bed.runner.stop()
    bed.stack.begin_lockstep(0.0)
    assert all(network.notifier is None for network in networks.values())
    bed.stack.end_lockstep()          # back on the threads, with the same short cycle
    assert all(network.notifier.timeout == sync_bus.NOTIFIER_CYCLE for network in networks.values())
