# indoor_lrf with the overlap head (per-node overlap probability; LOG "Session 37").
base: indoor_lrf
overlap_head: true
