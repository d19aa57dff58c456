"""The default simulated population, chosen by `python benchmarks/sim_population.py --write`
(generated; do not edit).

Calibrated subject seeds kept because every realism measure of each of their
screening sessions (seed bases 5000, 7000) lies inside the range of 3DC participants 1-12;
REJECTED names what put each other candidate outside. TYPICAL, the subject
of median screening accuracy, is the main job's default subject.
"""

SUBJECTS = (2, 3, 4, 5, 13, 35, 38, 43, 49, 53, 58, 61)
TYPICAL = 58
SCREEN_ACCURACY = {2: 0.9341, 3: 0.9231, 4: 0.901, 5: 0.9552, 13: 0.8964, 35: 0.9019, 38: 0.9023, 43: 0.9325, 49: 0.9364, 53: 0.8808, 58: 0.914, 61: 0.9214}
SCREEN_SEED_BASES = (5000, 7000)
REJECTED = {
    1: 'raw_accuracy 0.8532 outside 0.8598..0.9874 (screen 7000)',
    6: 'raw_accuracy 0.8097 outside 0.8598..0.9874 (screen 5000)',
    7: 'rms_ratio_open 13.71 outside 2.79..12.51 (screen 5000)',
    8: 'error_later 0.0028 outside 0.0058..0.126 (screen 5000)',
    9: 'raw_accuracy 0.8578 outside 0.8598..0.9874 (screen 5000)',
    10: 'rms_ratio_wrist_b 16.43 outside 4.157..15.9 (screen 7000)',
    11: 'raw_accuracy 0.8578 outside 0.8598..0.9874 (screen 7000)',
    12: 'rest_rep_level_log_sd 0.0494 outside 0.0498..0.2153 (screen 5000)',
    14: 'rest_rep_level_log_sd 0.0191 outside 0.0498..0.2153 (screen 5000)',
    15: 'raw_accuracy 0.8571 outside 0.8598..0.9874 (screen 5000)',
    16: 'hold_drift_pattern_log 0.047 outside 0.0493..0.0861 (screen 5000)',
    17: 'onset_ramp_ms 192 outside 232..744 (screen 5000)',
    18: 'raw_accuracy 0.7987 outside 0.8598..0.9874 (screen 5000)',
    19: 'rest_false_onsets_per_min 26.6 outside 0..19.59 (screen 5000)',
    20: 'raw_accuracy 0.8286 outside 0.8598..0.9874 (screen 7000)',
    21: 'raw_accuracy 0.8526 outside 0.8598..0.9874 (screen 5000)',
    22: 'raw_accuracy 0.7571 outside 0.8598..0.9874 (screen 7000)',
    23: 'hold_drift_pattern_log 0.0486 outside 0.0493..0.0861 (screen 7000)',
    24: 'pre_log_dev 0.1605 outside 0.1671..0.6322 (screen 5000)',
    25: 'hold_drift_pattern_log 0.0479 outside 0.0493..0.0861 (screen 5000)',
    26: 'pre_log_dev 0.149 outside 0.1671..0.6322 (screen 5000)',
    27: 'hold_drift_level_log_sd 0.1095 outside 0.1098..0.2437 (screen 5000)',
    28: 'error_later 0.0028 outside 0.0058..0.126 (screen 7000)',
    29: 'rest_rep_jitter_log_sd 0.0294 outside 0.0383..0.1665 (screen 5000)',
    30: 'rest_first_log_dev 0.1105 outside 0.1356..0.5677 (screen 7000)',
    31: 'rms_ratio_open 13.2 outside 2.79..12.51 (screen 5000)',
    32: 'raw_accuracy 0.7987 outside 0.8598..0.9874 (screen 5000)',
    33: 'raw_accuracy 0.8195 outside 0.8598..0.9874 (screen 5000)',
    34: 'raw_accuracy 0.8104 outside 0.8598..0.9874 (screen 5000)',
    36: 'pre_log_dev 0.1372 outside 0.1671..0.6322 (screen 7000)',
    37: 'rms_ratio_wrist_b 4.034 outside 4.157..15.9 (screen 5000)',
    39: 'rest_rep_level_log_sd 0.0476 outside 0.0498..0.2153 (screen 5000)',
    40: 'hold_drift_level_log_sd 0.1059 outside 0.1098..0.2437 (screen 5000)',
    41: 'rest_false_onsets_per_min 26.6 outside 0..19.59 (screen 5000)',
    42: 'median_frequency_hz 80.03 outside 80.07..135.7 (screen 5000)',
    44: 'hold_drift_pattern_log 0.0408 outside 0.0493..0.0861 (screen 5000)',
    45: 'raw_accuracy 0.7909 outside 0.8598..0.9874 (screen 5000)',
    46: 'onset_ramp_ms 224 outside 232..744 (screen 5000)',
    47: 'pre_log_dev 0.1655 outside 0.1671..0.6322 (screen 7000)',
    48: 'rest_rep_level_log_sd 0.2323 outside 0.0498..0.2153 (screen 7000)',
    50: 'raw_accuracy 0.8565 outside 0.8598..0.9874 (screen 5000)',
    51: 'rest_false_onsets_per_min 23.27 outside 0..19.59 (screen 5000)',
    52: 'raw_accuracy 0.6532 outside 0.8598..0.9874 (screen 7000)',
    54: 'raw_accuracy 0.839 outside 0.8598..0.9874 (screen 5000)',
    55: 'raw_accuracy 0.8558 outside 0.8598..0.9874 (screen 5000)',
    56: 'rest_rep_jitter_log_sd 0.0328 outside 0.0383..0.1665 (screen 5000)',
    57: 'raw_accuracy 0.8383 outside 0.8598..0.9874 (screen 5000)',
    59: 'rest_rep_level_log_sd 0.0363 outside 0.0498..0.2153 (screen 5000)',
    60: 'raw_accuracy 0.8247 outside 0.8598..0.9874 (screen 5000)',
}
RANGES_3DC = {
    'raw_accuracy': (0.8598, 0.9874),
    'error_first_0_5s': (0.1859, 0.641),
    'error_later': (0.0058, 0.126),
    'rest_false_onsets_per_min': (0.0, 19.5896),
    'rms_ratio_open': (2.7901, 12.5103),
    'rms_ratio_grasp': (1.325, 11.7037),
    'rms_ratio_wrist_a': (1.7224, 16.0278),
    'rms_ratio_wrist_b': (4.1573, 15.9037),
    'onset_ramp_ms': (232.0, 744.0),
    'median_frequency_hz': (80.0741, 135.7472),
    'rest_rep_level_log_sd': (0.0498, 0.2153),
    'rest_rep_jitter_log_sd': (0.0383, 0.1665),
    'rest_first_log_dev': (0.1356, 0.5677),
    'pre_log_dev': (0.1671, 0.6322),
    'hold_drift_level_log_mean': (-0.3795, -0.1461),
    'hold_drift_level_log_sd': (0.1098, 0.2437),
    'hold_drift_pattern_log': (0.0493, 0.0861),
}
