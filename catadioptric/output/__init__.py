"""What the commands print and write, beside the pipeline and under every command: progress
and interrupts (:mod:`.progress`), output paths checked before work starts (:mod:`.paths`),
tables and result files (:mod:`.results`), figures (:mod:`.figures`) and Mitsuba's log
(:mod:`.mitsuba_log`). Nothing here computes a result."""
