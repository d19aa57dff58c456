"""Desktop simulator of the myohand: a simulated subject's surface EMG, the
hand (servos, object, FSRs, coin motors) and a HAL that runs the unchanged
device application on them. numpy only (matplotlib for `--plot`).

Modules: `subjects` (seeded subjects), `scenario` (scripted sessions), `emg`
(EMG generator and ADC), `servo`, `hand`, `fsr`, `motor`, `clock`, `world`
(everything on one clock), `hal` (`SimHAL`), `replay` (recordings as the EMG
source), `recordings` (simulated training recordings), `metrics`,
`timeline` (log and plot), `session` (run and score), `__main__`
(`python -m hal_sim`); `bridge` and `board_pty` connect the world to the
device code in another interpreter or to a pseudo-terminal.
"""
