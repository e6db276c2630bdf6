"""The target's budgets for one generated step, checked against its manifest.

The TMS320F28335 runs the step in a 20 ms period at 150 MHz (3,000,000 cycles).
The control step may take 2% of it, 60,000 cycles by the manifest's estimate
(2% of the config's period: a 10 ms ``dt_s`` leaves 30,000),
and its static work vector and state together at most 8 KB of the 68 KB SARAM
(issue 3, SPEC section 5). The estimate grows with obstacle slots and critical
points (about 1,600 instructions per obstacle slot for the paper's arm), so a
config can leave the budget without any error in the code itself: this module
says so, and what to change.
"""

from __future__ import annotations

from dataclasses import dataclass

#: the share of the control period the step may take
PERIOD_SHARE = 0.02
#: 2% of the 3,000,000 cycles of a 20 ms period at 150 MHz
CYCLE_BUDGET = 60_000
#: static work vector + state (the step's own memory), bytes
MEMORY_BUDGET_BYTES = 8 * 1024


@dataclass(frozen=True)
class BudgetItem:
    """One budgeted quantity of a generated step."""

    name: str
    value: int
    limit: int
    unit: str

    @property
    def over(self) -> bool:
        return self.value > self.limit

    def describe(self) -> str:
        share = 100.0 * self.value / self.limit
        return f"{self.name} {self.value:,} of {self.limit:,} {self.unit} ({share:.1f}%)"


def cycle_budget(manifest: dict) -> int:
    """2% of the manifest's control period in C28x cycles (60,000 for 20 ms at 150 MHz)."""
    cyc = manifest["cycles"]
    return max(1, int(round(PERIOD_SHARE * cyc["cpu_hz"] * cyc["period_s"])))


def budget_items(manifest: dict) -> list[BudgetItem]:
    """The estimated C28x cycles and the static memory of the manifest's step, with their limits."""
    return [
        BudgetItem("estimated C28x cycles per step", int(manifest["cycles"]["cycles_per_step"]),
                   cycle_budget(manifest), "cycles"),
        BudgetItem("work + state", int(manifest["bytes"]["work_plus_state"]), MEMORY_BUDGET_BYTES, "bytes"),
    ]


def over_budget_message(manifest: dict) -> str | None:
    """One line naming every budget the step exceeds and what drives it; None when it fits."""
    over = [item for item in budget_items(manifest) if item.over]
    if not over:
        return None
    robot = manifest["robot"]
    return ("over the TMS320F28335 budget: " + "; ".join(item.describe() for item in over)
            + f". The step's cost grows with control.max_obstacles ({robot['obstacle_slots']} here), the "
            f"joints ({robot['joints']} here: robot.link_lengths_mm)"
            + (f" and clearance.evade_passes ({robot['evade_passes']} here)" if "evade_passes" in robot else "")
            + "; reduce one of them, or check the cycle count on the target before flashing "
            f"(the cycle budget is 2% of control.dt_s, {manifest['cycles']['period_s']:g} s here)")
