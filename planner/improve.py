"""The former home of the polish and balance phases, kept so old imports work.

The kRPP chain is now ``polish <- route <- balance <- krpp`` (one-way):
:mod:`planner.polish` improves one tour, :mod:`planner.route` routes one robot
(Sections IV-A.2 - IV-A.4) and :mod:`planner.balance` balances the plan.
"""

from planner.balance import default_iterations, improve, improve_plan, split_giant
from planner.polish import polish_seq, polish_tour, seq_cost, seq_tour

__all__ = ["polish_tour", "polish_seq", "seq_cost", "seq_tour", "improve_plan", "improve", "split_giant", "default_iterations"]
