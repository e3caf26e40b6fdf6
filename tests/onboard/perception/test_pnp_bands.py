"""PnP's claimed covariance is honest where the planar ambiguity bites (issue 16)."""

from sim.experiments.pnp_bands import exp_pnp_bands


def test_pnp_sigma_covers_its_error_in_every_height_band(camera):
    res = exp_pnp_bands(camera, seed=3, frames=12)
    for band in res["bands"]:
        assert band["fixes"] >= 8, band
        assert band["frac_outside_3sigma"] <= 0.1, band
    high = [b for b in res["bands"] if b["lo_m"] >= 8.0]
    assert all(b["frac_ambiguous"] > 0.2 for b in high), high  # flagged, not trusted
