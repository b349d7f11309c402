# Timing of one trial on the wall clock. In lock-step mode the plant waits for every command,
# so no deadline exists: the mode is MODE_LOCKSTEP and every figure is zero.

string MODE_LOCKSTEP='lockstep'  # the plant steps once it holds all commands of the sample
string MODE_WALL='wall'          # the plant steps on a wall-clock period, late or not

string mode                # MODE_LOCKSTEP or MODE_WALL
uint32[] overruns          # per axis, in the record's axis order (x1, x2, y): commands that
                           # missed their sample's deadline
uint32 longest_miss_run    # longest run of consecutive samples with at least one missed command
float64 latency_p50        # state-to-command latency, median (s)
float64 latency_p99        # state-to-command latency, 99th percentile (s)
float64 latency_max        # state-to-command latency, worst (s)
float64 period_mean        # plant step period on the wall clock, mean (s)
float64 period_std         # plant step period, standard deviation (s)
float64 period_worst       # plant step period, longest (s)
uint32 collections         # garbage collections that ran in the plant's process inside the
                           # trial (gantry_common.collector holds them off: normally 0)
uint32 samples             # samples these figures cover
float64 latency_bin_width  # width of each bin of latency_histogram (s)
uint32[] latency_histogram # commands by latency: bin i counts [i, i + 1) widths; the last bin
                           # also counts every longer one
