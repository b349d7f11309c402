# The plant's series of one axis over a trial, one value per sample k = 0..N-1.

string axis          # 'x1', 'x2' or 'y'
float64[] position   # position the plant published at sample k (m)
float64[] velocity   # velocity the plant published at sample k (m/s)
float64[] force      # motor force applied over the period before sample k; 0 at k = 0 (N)
float64[] command    # current command applied from sample k on (A)
uint32[] held        # wall clock: the samples k whose command had not come by the deadline,
                     # so the axis's previous current was applied again; empty in lock-step
