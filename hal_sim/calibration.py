"""3DC physiology measured by `python benchmarks/measure_3dc.py` (generated; do not edit).

Participants 1,2,3,4,5,6,7,8,9,10,11,12 of the shared 3DC recordings (1000 Hz, int16 counts), channels 0,3,7,
both blocks. Patterns are log(steady window RMS / rest RMS) per active class
(open, grasp, wrist_flexion, wrist_extension) x channel; scalars give the
median, min and max over participants (units in the key: _ms, _hz, _log_sd
natural-log standard deviations, _frac fractions).
"""

MEASURED = {
    'block_shift_log_sd': {"median": 0.0495, "min": 0.0068, "max": 0.1125, "per_participant": [0.0305, 0.0455, 0.0535, 0.1125, 0.0255, 0.0677, 0.0068, 0.0291, 0.0568, 0.0591, 0.0582, 0.0128]},
    'effort_log_sd': {"median": 0.182, "min": 0.097, "max": 0.2768, "per_participant": [0.1319, 0.2768, 0.2075, 0.2514, 0.1808, 0.097, 0.2471, 0.1146, 0.1833, 0.1399, 0.1499, 0.2757]},
    'hold_log_sd': {"median": 0.2057, "min": 0.1538, "max": 0.2396, "per_participant": [0.2115, 0.2068, 0.2047, 0.228, 0.2253, 0.1922, 0.2341, 0.1925, 0.1866, 0.1538, 0.1878, 0.2396]},
    'jitter_log_sd': {"median": 0.0791, "min": 0.0666, "max": 0.1277, "per_participant": [0.0884, 0.1277, 0.1096, 0.1066, 0.0723, 0.071, 0.0754, 0.0728, 0.0804, 0.0777, 0.1183, 0.0666]},
    'mains_frac': {"median": 0.0918, "min": 0.0628, "max": 0.1577, "per_participant": [0.1577, 0.0831, 0.0628, 0.1062, 0.0887, 0.1144, 0.0826, 0.1106, 0.0744, 0.1495, 0.0822, 0.0949]},
    'mdf_hz': {"median": 105.1187, "min": 80.0741, "max": 135.7472, "per_participant": [92.2602, 96.7457, 99.2268, 95.4826, 111.0962, 135.7472, 125.7632, 126.7754, 124.3395, 80.0741, 98.606, 111.0106]},
    'mdf_rest_hz': {"median": 66.1494, "min": 45.8529, "max": 117.2219, "per_participant": [67.1081, 55.9307, 45.8529, 53.0216, 82.5123, 91.2745, 112.2879, 100.5375, 117.2219, 52.9942, 64.7242, 65.1907]},
    'overshoot': {"median": 2.4334, "min": 1.913, "max": 3.2605, "per_participant": [2.2882, 2.8534, 1.9949, 2.0007, 1.913, 2.3799, 2.596, 3.2605, 2.487, 2.8663, 2.1036, 2.7041]},
    'participants': [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12],
    'pattern_level_sd': 0.436,
    'pattern_log_mean': [[2.239, 1.94, 1.444], [1.718, 1.971, 1.43], [1.484, 1.994, 1.482], [2.643, 1.802, 1.629]],
    'pattern_log_sd': [[0.49, 0.62, 0.547], [0.752, 0.734, 0.58], [0.595, 0.756, 0.782], [0.606, 0.484, 0.422]],
    'pattern_resid_log_sd': [[0.347, 0.359, 0.477], [0.512, 0.413, 0.456], [0.463, 0.498, 0.559], [0.557, 0.23, 0.385]],
    'pre_log_dev': {"median": 0.2768, "min": 0.1671, "max": 0.6322, "per_participant": [0.2225, 0.2918, 0.6322, 0.2699, 0.4005, 0.2294, 0.1671, 0.302, 0.2768]},
    'ramp_ms': {"median": 420.0, "min": 232.0, "max": 744.0, "per_participant": [448.0, 232.0, 744.0, 440.0, 496.0, 600.0, 400.0, 568.0, 352.0, 256.0, 384.0, 320.0]},
    'rest_burst_frac': {"median": 0.0, "min": 0.0, "max": 0.0199, "per_participant": [0.0, 0.0, 0.0022, 0.0, 0.0, 0.0, 0.0, 0.0045, 0.0, 0.0199, 0.0, 0.0]},
    'rest_channel_log_sd': 0.217,
    'rest_first_log_dev': {"median": 0.3406, "min": 0.1356, "max": 0.5677, "per_participant": [0.3093, 0.3734, 0.2211, 0.261, 0.2922, 0.5677, 0.3929, 0.1507, 0.4765, 0.3718, 0.3857, 0.1356]},
    'rest_log_sd': {"median": 0.1464, "min": 0.116, "max": 0.2659, "per_participant": [0.1317, 0.1478, 0.1586, 0.1484, 0.1282, 0.1347, 0.145, 0.1311, 0.116, 0.2659, 0.148, 0.1525]},
    'rest_rep_jitter_log_sd': {"median": 0.0855, "min": 0.0383, "max": 0.1665, "per_participant": [0.1665, 0.0747, 0.0383, 0.0757, 0.1142, 0.147, 0.1017, 0.0954, 0.0515, 0.1245, 0.0681, 0.0542]},
    'rest_rep_level_log_sd': {"median": 0.1012, "min": 0.0498, "max": 0.2153, "per_participant": [0.1259, 0.0785, 0.1029, 0.0994, 0.1241, 0.139, 0.2153, 0.0633, 0.1506, 0.0621, 0.0498, 0.0758]},
    'rest_rms_counts_median': 25.4,
    'rms_ratio_max': [12.51, 11.704, 16.028, 15.904],
    'rms_ratio_min': [2.79, 1.325, 1.722, 4.157],
}
