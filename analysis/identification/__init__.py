"""Friction identification (docs/design.md section 5, the paper's section 3) from recorded runs.

Data flow: run tables (:mod:`.segments` finds the steady constant-velocity runs and the
presliding holds) → :mod:`.stribeck` (F_s, F_c, v_s, σ2 per direction, eq. 30) →
:mod:`.presliding` (σ0 from the steps, σ1 from eq. 36) → :mod:`.result` (the friction file
the controller loads, JSON) → :mod:`.report`. :mod:`.experiment` runs the experiments.
"""
