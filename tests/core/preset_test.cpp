#include "impactsim/core/preset.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <string>
#include <vector>

namespace impactsim::core {
namespace {

TEST(Preset, PresetsSetTheTwoSwitches) {
  ControllerConfig cfg;
  apply_preset(Preset::min_norm, cfg);
  EXPECT_EQ(cfg.term_mode[Term::torque], TermMode::off);
  EXPECT_EQ(cfg.term_mode[Term::impact], TermMode::off);
  apply_preset(Preset::baseline, cfg);
  EXPECT_EQ(cfg.term_mode[Term::torque], TermMode::switched);
  EXPECT_EQ(cfg.term_mode[Term::impact], TermMode::off);
  apply_preset(Preset::proposed, cfg);
  EXPECT_EQ(cfg.term_mode[Term::torque], TermMode::switched);
  EXPECT_EQ(cfg.term_mode[Term::impact], TermMode::switched);
}


TEST(Preset, RobustPresetSetsItsIngredients) {
  ControllerConfig cfg;
  apply_preset(Preset::robust, cfg);
  EXPECT_EQ(cfg.term_mode[Term::torque], TermMode::switched);
  EXPECT_EQ(cfg.term_mode[Term::impact], TermMode::always);
  EXPECT_EQ(cfg.kappa_mode, KappaMode::bounded);
  EXPECT_EQ(cfg.kappa_fraction, 0.5);
  EXPECT_EQ(cfg.null_damping, 50.0);
  EXPECT_EQ(to_string(Preset::robust), "robust");
}

TEST(Preset, QpPresetSetsItsIngredients) {
  const ControllerConfig cfg = preset_config(Preset::qp);
  EXPECT_EQ(cfg.term_mode[Term::torque], TermMode::off);
  EXPECT_EQ(cfg.term_mode[Term::impact], TermMode::off);
  EXPECT_EQ(cfg.term_mode[Term::damping], TermMode::always);
  EXPECT_EQ(cfg.term_mode[Term::floor], TermMode::always);
  EXPECT_EQ(cfg.floor_gain, kQpFloorGain);
  EXPECT_EQ(cfg.null_damping, kQpNullDamping);
  EXPECT_EQ(kQpNullDamping * kQpNullDamping, 4 * kQpFloorGain);  // critically damped
  EXPECT_TRUE(cfg.torque_qp);
  EXPECT_EQ(to_string(Preset::qp), "qp");
  for (Preset p : {Preset::min_norm, Preset::baseline, Preset::proposed, Preset::robust}) {
    EXPECT_EQ(preset_config(p).torque_qp, p == Preset::robust) << "robust's bound covers the whole command";
    EXPECT_EQ(preset_config(p).term_mode[Term::floor], TermMode::off);
  }
}

TEST(Preset, DecidesExactlyItsNamedFieldsWhateverCameBefore) {
  // Two configs that differ in every field: after apply_preset they agree on
  // every field the preset names and still differ in every other one.
  ControllerConfig a, b;
  for (const TermInfo& t : kTerms) {
    a.term_mode[t.term] = TermMode::off;
    b.term_mode[t.term] = TermMode::always;
  }
  a.kappa_mode = KappaMode::fixed;
  b.kappa_mode = KappaMode::bounded;
  a.kappa_fraction = 0.1;
  b.kappa_fraction = 0.7;
  a.null_damping = 3.0;
  b.null_damping = 900.0;
  a.hold_prediction = false;
  b.hold_prediction = true;
  a.floor_gain = 1.0;
  b.floor_gain = 77.0;
  a.torque_qp = false;
  b.torque_qp = true;
  a.kappa = 1.0;
  b.kappa = 2.0;
  a.kp = Vec2(1, 1);
  b.kp = Vec2(2, 2);
  a.kv = Vec2(1, 1);
  b.kv = Vec2(2, 2);
  a.saturate = false;
  b.saturate = true;
  a.inverse = GeneralizedInverse::pseudoinverse;
  b.inverse = GeneralizedInverse::inertia_squared;
  a.impact_wall = 0;
  b.impact_wall = 1;
  a.torque_limit = JointVec::Constant(3, 1.0);
  b.torque_limit = JointVec::Constant(3, 2.0);
  for (Preset p : kPresets) {
    ControllerConfig pa = a, pb = b;
    apply_preset(p, pa);
    apply_preset(p, pb);
    SCOPED_TRACE(std::string(to_string(p)));
    // Decided: equal, and equal to preset_config's.
    EXPECT_EQ(pa.term_mode, pb.term_mode);
    EXPECT_EQ(pa.kappa_mode, pb.kappa_mode);
    EXPECT_EQ(pa.kappa_fraction, pb.kappa_fraction);
    EXPECT_EQ(pa.null_damping, pb.null_damping);
    EXPECT_EQ(pa.hold_prediction, pb.hold_prediction);
    EXPECT_EQ(pa.floor_gain, pb.floor_gain);
    EXPECT_EQ(pa.torque_qp, pb.torque_qp);
    EXPECT_EQ(pa.term_mode, preset_config(p).term_mode);
    // Not decided: left as they were.
    EXPECT_EQ(pa.kappa, 1.0);
    EXPECT_EQ(pb.kappa, 2.0);
    EXPECT_EQ(pa.kp, a.kp);
    EXPECT_EQ(pb.kv, b.kv);
    EXPECT_EQ(pb.saturate, true);
    EXPECT_EQ(pb.inverse, GeneralizedInverse::inertia_squared);
    EXPECT_EQ(pb.impact_wall, 1);
    EXPECT_EQ(pb.torque_limit, b.torque_limit);
  }
}

TEST(Preset, NamesTheFieldsItDecides) {
  const std::vector<std::string> fields = preset_fields();
  for (const TermInfo& t : kTerms)
    EXPECT_NE(std::find(fields.begin(), fields.end(), std::string(t.name) + "_term"), fields.end());
  for (const char* f : {"kappa_mode", "kappa_fraction", "null_damping", "hold_prediction", "floor_gain", "torque_qp"})
    EXPECT_NE(std::find(fields.begin(), fields.end(), f), fields.end()) << f;
  EXPECT_EQ(fields.size(), static_cast<std::size_t>(kTermCount) + 6);
}

TEST(Preset, ProposedIsTheDefaultConfigAndNamesRoundTrip) {
  const ControllerConfig defaults, proposed = preset_config(Preset::proposed);
  EXPECT_EQ(defaults.term_mode, proposed.term_mode);
  EXPECT_EQ(defaults.kappa_mode, proposed.kappa_mode);
  EXPECT_EQ(defaults.null_damping, proposed.null_damping);
  EXPECT_EQ(preset_config(Preset::min_norm).term_mode[Term::damping], TermMode::off);
  for (Preset p : kPresets) EXPECT_EQ(parse_preset(to_string(p)), p);
  EXPECT_FALSE(parse_preset("Robust"));
}

}  // namespace
}  // namespace impactsim::core
