# The paper's four impedance requirements (Section IV-A), checked per demonstration
# (teleimpedance.analysis.impedance_check, CLI teleimpedance-check-impedance, docs/inspection.md).

# Stiffness levels of the commanded K_d (actions/stiffness). A sample is "low" when every axis
# of the group is at or below low_max, "high" when every axis is at or above high_min.
# The defaults split the teleop FSR ranges (config/teleop.yaml: 150..1200 N/m, 10..60 Nm/rad)
# at about one third and two thirds.
levels:
  translational:
    low_max: 500.0        # [N/m] kx, ky, kz all <= this: low
    high_min: 850.0       # [N/m] kx, ky, kz all >= this: high
  rotational:
    low_max: 27.0         # [Nm/rad] krx, kry, krz all <= this: low
    high_min: 43.0        # [Nm/rad] krx, kry, krz all >= this: high

# What each phase requires (low or high, per group; "any" = not checked).
phases:
  reach:       {translational: low,  rotational: low}    # (1) low while reaching the peg
  carry:       {translational: high, rotational: high}   # (2) high while carrying it
  near_hole:   {translational: low,  rotational: low}    # (3) low near the hole
  insert:      {translational: high, rotational: low}    # (4) high translational, low rotational

# How the phases are found in the recorded task state, gripper command and peg-hole distance.
segmentation:
  lift_height: 0.01        # [m] peg centre this much above its first recorded height: lifted (carry starts)
  near_hole_lateral: 0.02  # [m] peg axis this close to the hole axis (horizontally) ...
  near_hole_height: 0.1    # [m] ... with the peg's bottom at most this high above the rim: near the hole
  entry_height: 0.006      # [m] peg over the opening with its bottom at most this above the rim (or in the hole): inserting

# The verdict of a phase.
verdict:
  transition_margin: 0.5   # [s] left out at each end of a phase (the operator's reaction and the stiffness rate limit)
  min_fraction:            # [1] share of the phase's (trimmed) samples that must meet the requirement
    reach: 0.8
    carry: 0.8
    near_hole: 0.7         # lower: the operator lowers the impedance only once over the hole
    insert: 0.8
  min_duration: 0.2        # [s] a phase shorter than this is judged on all its samples, untrimmed
