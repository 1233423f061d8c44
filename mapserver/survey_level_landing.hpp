// Where a survey beam lands on a level place, and whether that is known.
//
// On level ground a beam samples a place only where it comes down onto it:
// a beam that passes a few centimetres under the place's height at its
// distance met the ground metres before it, one just over it metres
// beyond. And at a grazing depression a ≈ H / h (H the sensor's height over
// the place, h the distance) the landing moves by about h · dθ / a for a
// tilt dθ of the sensor: the survey vehicle pitches and rolls with the road
// (SurveyReach::attitude_deg), and a viewpoint records no attitude. So a
// beam 1.8 deg down from 1.6 m lands at 51 m level, anywhere from 44 to 61
// m under +-0.3 deg, and the ground between a far survey's rings is
// sampled, if at all, where its pitch happened to put them (the band of
// lawn between the 30 m ring and the 50 m crop, docs/results.md session 20).
#pragma once

namespace fleetmap {

// Whether a beam of depression `depression_rad` (> 0: downward) from a
// sensor `height_m` over a level place `distance_m` away (horizontally)
// lands within `reach_m` of it for at least half of the tilts in
// +-attitude_rad (uniform); attitude 0: at the level sensor's own landing.
bool beam_lands_on_level_place(double depression_rad, double height_m, double distance_m, double reach_m,
                               double attitude_rad);

}  // namespace fleetmap
