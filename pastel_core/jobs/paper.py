"""The paper's published numbers (pastel-paper.tex), for comparison tables.

Keys are pastel's headline metric keys: psnr/ssim/lpips are full-image, the
m-prefixed ones covisibility-masked (DyCheck protocol).
"""

from pastel_core.artifacts.jobs import Metrics


def _row(psnr: float, ssim: float | None, lpips: float, mpsnr: float | None = None, mssim: float | None = None,
         mlpips: float | None = None) -> Metrics:
    row = {"psnr": psnr, "lpips": lpips} | ({} if ssim is None else {"ssim": ssim})
    if mpsnr is not None:
        row |= {"mpsnr": mpsnr, "mssim": mssim, "mlpips": mlpips}
    return row


#: PASTEL's rows of Table 1 (DyCheck iPhone), Table 2 (Kubric-4D) and the supplementary Nvidia table (NSFF
#: scenes, DynamicNeRF's protocol: PSNR and LPIPS only), by benchmark dataset (``benchmark.DATASETS``).
PUBLISHED: dict[str, Metrics] = {
    "dycheck": _row(18.54, 0.582, 0.335, 19.75, 0.739, 0.247),
    "kubric4d": _row(22.75, 0.733, 0.212, 24.25, 0.781, 0.149),
    "nsff": _row(26.75, None, 0.068),
}

#: Table 4 (components) and the supplementary tables (M, L, epsilon, depth and pose noise), DyCheck.
ABLATION: dict[tuple[str, str], Metrics] = {
    ("components", "Full model"): _row(18.54, 0.582, 0.335, 19.75, 0.739, 0.247),
    ("components", "w/o panorama (linear)"): _row(15.73, 0.497, 0.370, 19.42, 0.728, 0.249),
    ("components", "Cartesian-TopK"): _row(17.31, 0.548, 0.352, 19.55, 0.733, 0.251),
    ("components", "w/o trajectory alignment"): _row(17.87, 0.572, 0.342, 19.57, 0.736, 0.247),
    ("components", "w/o view expansion"): _row(17.44, 0.564, 0.357, 19.45, 0.733, 0.250),
    ("components", "w/o strategic supervision"): _row(14.09, 0.306, 0.548, 14.80, 0.506, 0.445),
    ("M", "2"): _row(17.70, 0.573, 0.355),
    ("M", "8"): _row(18.54, 0.582, 0.335),
    ("M", "32"): _row(17.98, 0.578, 0.342),
    ("L", "12"): _row(17.88, 0.575, 0.352),
    ("L", "49"): _row(18.54, 0.582, 0.335),
    ("L", "196"): _row(17.61, 0.573, 0.357),
    ("epsilon", "0.1"): _row(18.29, 0.569, 0.350),
    ("epsilon", "0.3"): _row(18.54, 0.582, 0.335),
    ("epsilon", "0.5"): _row(18.06, 0.560, 0.358),
    ("depth noise", "0%"): _row(18.54, 0.582, 0.335),
    ("depth noise", "1%"): _row(18.29, 0.569, 0.350),
    ("depth noise", "5%"): _row(17.40, 0.532, 0.394),
    ("depth noise", "20%"): _row(15.24, 0.426, 0.500),
    ("pose noise", "0 deg"): _row(18.54, 0.582, 0.335),
    ("pose noise", "1 deg"): _row(18.26, 0.567, 0.346),
    ("pose noise", "5 deg"): _row(17.17, 0.505, 0.412),
    ("pose noise", "20 deg"): _row(14.63, 0.395, 0.545),
}

#: Published rows that look wrong, and why: the ablation tables show them flagged, and the ordering checks leave
#: them out (``tests/jobs/test_ablation.py`` checks each reason against the rows).
SUSPECT: dict[tuple[str, str], str] = {
    ("depth noise", "1%"): "the paper's row repeats its epsilon = 0.1 row exactly (18.29, 0.569, 0.350): "
                           "probably a copy error in the supplementary table",
}
