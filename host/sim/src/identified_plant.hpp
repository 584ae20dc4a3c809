// The plant file of an identification (`ldm-sim identify --out`): the ideal plant that realises
// the identified model and the [identified] table of its uncertainty, from host/identify's fit.
// Shared by the identify subcommand and the tests that plan with an identified calibration.
#pragma once

#include <string>

#include "ldm/host/plant.hpp"
#include "ldm/identify/current.hpp"
#include "ldm/identify/identify.hpp"
#include "plant_file.hpp"

namespace ldm::sim::cli {

// The ideal plant of the identified dynamics (omega, zeta, gain) on the default plant's mass,
// resistance and supply, which the ideal model's response does not depend on (inductance,
// back-EMF and friction 0; the coil's lag is left out), its end stops the default plant's widened
// to the positions recorded (in the plant's coordinates: without the sensor's offset). Not
// validated: check PlantParams::validate().
host::PlantParams identified_plant(const identify::Fit& fit, const identify::Recording& recording);

// The [identified] table of the fit: estimates, standard errors, the dead band's shares (the band
// the fit was given, identify::Options::dead_band_m), correlations and the fit's figures, with
// the recording's file name.
IdentifiedModel identified_table(const identify::Fit& fit, const std::string& source_csv, double dead_band_m);

// The whole coil of a sensorless fit given the moving mass (identify::CurrentOptions::mass_kg: the
// fit has the force constant): stiffness m w^2, damping 2 zeta_m w m, force constant = back-EMF
// constant (SI units: the same coil), the fitted R and L, the supply; friction 0, the default
// plant's end stops. Not validated.
host::PlantParams identified_coil(const identify::CurrentFit& fit, double mass_kg, double supply_v);

// The [identified] table of a sensorless fit (coil_tau_s = L / R; no offset or correlations).
IdentifiedModel identified_table(const identify::CurrentFit& fit, const std::string& source_csv);

}  // namespace ldm::sim::cli
