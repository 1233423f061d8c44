#include "tools/localize_settings.hpp"

#include <memory>

#include "mapserver/survey_viewpoints.hpp"
#include "tools/dataset/sensor_csv.hpp"

namespace fleetmap::tools {

LocalizerSettings localizer_defaults(LocalizerMethod method) {
  LocalizerSettings settings;
  settings.method = method;
  return settings;
}

LocalizerSettings localizer_settings_for_dataset(const dataset::DatasetMetadata& meta, LocalizerMethod method,
                                                 int threads) {
  LocalizerSettings settings = localizer_defaults(method);
  apply_dataset_metadata(meta, threads, settings);
  return settings;
}

void apply_dataset_metadata(const dataset::DatasetMetadata& meta, int threads, LocalizerSettings& settings) {
  settings.T_base_imu = meta.imu_to_base.as_isometry();
  settings.T_base_lidar = meta.lidar_to_base.as_isometry();
  settings.gnss_lever_arm_base_m = meta.gnss_antenna_in_base_m;
  settings.sweep_period_s = meta.lidar.sweep_period_s;
  settings.ndt.num_threads = threads;
  settings.mismatch.free_space.num_threads = threads;
  settings.mismatch.unix_offset_s = meta.start_unix_s;
  // The IMU's data-sheet noise when the dataset states it.
  if (auto it = meta.noise.find("imu"); it != meta.noise.end()) {
    const auto& n = it->second;
    auto take = [&](const char* key, double& dst) {
      if (auto f = n.find(key); f != n.end() && f->second > 0.0) dst = f->second;
    };
    // Inflated by 2: the filter's discretisation and unmodelled effects
    // (vibration, lever arm dynamics) add to the white noise of the sheet.
    take("gyro_noise_density_radps_sqrthz", settings.ukf.noise.gyro_noise_density);
    take("accel_noise_density_mps2_sqrthz", settings.ukf.noise.accel_noise_density);
    take("gyro_bias_random_walk_radps2_sqrthz", settings.ukf.noise.gyro_bias_random_walk);
    take("accel_bias_random_walk_mps3_sqrthz", settings.ukf.noise.accel_bias_random_walk);
    settings.ukf.noise.gyro_noise_density *= 2.0;
    settings.ukf.noise.accel_noise_density *= 2.0;
  }
}

Status load_survey_viewpoints(const std::string& dataset_dir, const std::string& option,
                              TileMismatchSettings& settings) {
  if (option == "none") {
    settings.use_survey_viewpoints = false;
    return Status::Ok();
  }
  const std::string path = option.empty() ? dataset_dir + "/" + dataset::files::kPriorMapViewpoints : option;
  Result<SurveyViewpoints> viewpoints = SurveyViewpoints::load_csv(path);
  if (viewpoints.ok()) {
    settings.survey_viewpoints = std::make_shared<const SurveyViewpoints>(std::move(viewpoints).value());
    return Status::Ok();
  }
  if (option.empty() && viewpoints.status().code() == StatusCode::kNotFound) return Status::Ok();
  return viewpoints.status();
}

}  // namespace fleetmap::tools
