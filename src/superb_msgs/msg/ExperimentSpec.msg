# One experiment run as sequenced by the sequencer.

string campaign                  # campaign name (bag folder bags/<campaign>/)
string run_id                    # run name; the recorder never overwrites an existing run folder
ProfileSpec profile              # the motion (dof, start pose, target acceleration or limits)
string build                     # "balanced" or "unbalanced" (counter-masses fitted or removed)
uint32 repetitions               # number of repetitions of the profile (>= 1)
float64 settle_time              # s, recording continues this long after the motion ends
float64 tare_duration            # s, averaging window for the tare; 0 = default
string notes                     # free text stored in the run metadata
