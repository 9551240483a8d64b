"""The stability guard's reduction of the loop matrix to its dynamics
(``runtime.stability_guard._dynamic_states``), on matrices whose answer is read off by
hand: a state whose row is ``e_i`` (a constant: a flag, an idle observer) and one whose
column is ``e_i`` (an accumulator nothing reads) each add a lone eigenvalue 1 that is
neither growth nor decay, and are dropped, until none is left.

None of the registry's laws has a constant state that the loop reads on the example
scenes (checked by hand, tranche 7), so these matrices are the only place the first
rule is seen at work."""

import numpy as np

from hapticlab.runtime.stability_guard import _dynamic_states


def test_a_constant_state_that_is_read_is_dropped():
    # x' = 0.5 x + f, f' = f: eigenvalues 0.5 and the flag's lone 1
    J0 = np.array([[0.5, 1.0], [0.0, 1.0]])
    assert sorted(np.linalg.eigvals(J0)) == [0.5, 1.0]
    assert _dynamic_states(J0, None) == [0]


def test_an_accumulator_nothing_reads_is_dropped():
    # x' = 0.5 x, w' = w + x (a work log): the same eigenvalues, by the column rule
    J0 = np.array([[0.5, 0.0], [1.0, 1.0]])
    assert _dynamic_states(J0, None) == [0]


def test_a_state_is_kept_unless_both_matrices_say_so_and_the_rule_repeats():
    # the delayed map J1 reads the flag: it stays, and so does its lone 1
    J0 = np.array([[0.5, 1.0], [0.0, 1.0]])
    J1 = np.array([[0.5, 1.0], [0.3, 1.0]])
    assert _dynamic_states(J0, J1) == [0, 1]
    # the accumulator 2 reads the accumulator 1: once 2 is dropped, nothing reads 1, and
    # it goes on the second pass
    J0 = np.array([[0.9, 0.0, 0.0], [0.2, 1.0, 0.0], [0.0, 1.0, 1.0]])
    assert _dynamic_states(J0, None) == [0]
    # a near-identity row beyond 1e-9 is dynamics
    J0 = np.array([[0.5, 1.0], [0.0, 1.0 + 2e-9]])
    assert _dynamic_states(J0, None) == [0, 1]
