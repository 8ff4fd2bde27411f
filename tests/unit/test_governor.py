"""The thread governor of run.threads = 0 (sdec_cli.governor), on a fake clock and fake speeds:
it keeps the faster count, probes the other with backing off, and leaves every core at once
when the kernel reports a thread missing its meetings."""

from sdec_cli import governor as G


class Machine:
    """Steps per second at each thread count, and a clock that the calls advance."""

    def __init__(self, rates):
        self.rates = dict(rates)
        self.now = 0.0
        self.count = None
        self.alone = 0

    def set_threads(self, k):
        self.count = k


def drive(m, gov, calls, alone_at=()):
    """``calls`` calls of 0.5 s (probes 0.05 s) at the governor's counts; their counts."""
    counts = []
    for c in range(calls):
        probe = gov.plan()
        seconds = G.PROBE_SECONDS if probe else 0.5
        k = gov.count
        if c in alone_at and k > 1:
            m.alone += 10
        m.now += seconds
        gov.done(int(m.rates[k] * seconds), seconds)
        counts.append(k)
    return counts


def make(rates):
    m = Machine(rates)
    return m, G.Governor(2, m.set_threads, lambda: m.alone, clock=lambda: m.now)


def test_quiet_machine_stays_on_every_core_and_probes_less_and_less():
    m, gov = make({1: 1000.0, 2: 1900.0})
    counts = drive(m, gov, 200)
    assert counts[0] == 2 and gov.current == 2
    probes = [c for c, k in enumerate(counts) if k == 1]
    gaps = [b - a for a, b in zip(probes, probes[1:])]
    assert gaps == sorted(gaps) and gaps[-1] > 4 * gaps[0]  # backing off
    # one probe per MAX_PROBE_INTERVAL at the end: the time on one thread is small
    assert gov.seconds[1] < 0.02 * gov.seconds[2]


def test_busy_machine_moves_to_one_thread_after_the_first_probe():
    m, gov = make({1: 1000.0, 2: 300.0})
    counts = drive(m, gov, 50)
    assert counts[:3] == [2, 1, 1] and gov.current == 1 and gov.switches == 1
    # it keeps probing every core, less and less often
    assert 2 <= counts[3:].count(2) <= 8


def test_a_count_that_is_barely_faster_does_not_take_over():
    m, gov = make({1: 1000.0, 2: 1030.0})  # 3 %: within MARGIN
    m.rates = {1: 1000.0, 2: 1030.0}
    gov.current = gov.count = 1
    drive(m, gov, 30)
    assert gov.current == 1 and gov.switches == 0


def test_the_machine_frees_up_and_every_core_comes_back():
    m, gov = make({1: 1000.0, 2: 300.0})
    drive(m, gov, 20)
    assert gov.current == 1
    m.rates[2] = 1900.0
    drive(m, gov, 200)
    assert gov.current == 2 and gov.switches == 2


def test_a_thread_missing_its_meetings_means_one_thread_at_once():
    m, gov = make({1: 1000.0, 2: 1900.0})
    counts = drive(m, gov, 6, alone_at={5})
    assert counts[5] == 2 and gov.current == 1 and gov.switches == 1
    assert drive(m, gov, 1) == [1]
    # the next probe of every core (at the shortest interval) finds it faster again
    drive(m, gov, 10)
    assert gov.current == 2 and gov.switches == 2


def test_calls_too_short_to_time_are_ignored():
    m, gov = make({1: 1000.0, 2: 1900.0})
    gov.plan()
    gov.done(1, 0.0001)
    assert gov.rate == {} and not gov.plan()
