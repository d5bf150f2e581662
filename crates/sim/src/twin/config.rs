//! What a twin is built from: [`TwinConfig`].

use super::*;
#[cfg(feature = "serve")]
use crate::cli::SimArgs;

/// Everything a [`Twin`] is built from.
///
/// [`Default`]: the default plant (3 m x 2 m arena, rover in the middle),
/// seed 0, a fresh in-memory NVM, SW1 released (Central role), no trace.
pub struct TwinConfig {
    /// The physical rover and its arena; its `seed` seeds every noise
    /// stream.
    pub plant: PlantConfig,
    /// The settings memory.
    pub nvm: Nvm,
    /// SW1's level at power-on: held boots the Peripheral role (D19).
    pub sw1: ButtonState,
    /// Where the event trace goes, if anywhere.
    pub trace: Option<Trace>,
}

impl std::fmt::Debug for TwinConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TwinConfig")
            .field("plant", &self.plant)
            .field("nvm", &self.nvm)
            .field("sw1", &self.sw1)
            .field("trace", &self.trace.is_some())
            .finish()
    }
}

impl Default for TwinConfig {
    fn default() -> Self {
        TwinConfig {
            plant: PlantConfig::default(),
            nvm: Nvm::Memory(MemNvm::new(nvm::DEFAULT_CAPACITY)),
            sw1: ButtonState::Released,
            trace: None,
        }
    }
}

impl TwinConfig {
    /// Sets the seed of every random stream.
    #[must_use]
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.plant.seed = seed;
        self
    }

    /// Sets the plant configuration (keeping its own seed).
    #[must_use]
    pub fn with_plant(mut self, plant: PlantConfig) -> Self {
        self.plant = plant;
        self
    }

    /// Sets the NVM.
    #[must_use]
    pub fn with_nvm(mut self, nvm: Nvm) -> Self {
        self.nvm = nvm;
        self
    }

    /// Boots in `role`: SW1 held for [`Role::Peripheral`].
    #[must_use]
    pub fn with_role(mut self, role: Role) -> Self {
        self.sw1 = match role {
            Role::Central => ButtonState::Released,
            Role::Peripheral => ButtonState::Pressed,
        };
        self
    }

    /// Sends the event trace to `trace`.
    #[must_use]
    pub fn with_trace(mut self, trace: Trace) -> Self {
        self.trace = Some(trace);
        self
    }

    /// The seed.
    #[must_use]
    pub fn seed(&self) -> u64 {
        self.plant.seed
    }

    /// The configuration `rover sim` options describe: plant, seed, NVM
    /// (`--nvm`, opened here), role (`--peripheral`), trace (`--trace`,
    /// created here).
    ///
    /// # Errors
    /// [`TwinError`] if the plant options do not fit together or a file
    /// cannot be opened.
    #[cfg(feature = "serve")]
    pub fn from_args(args: &SimArgs) -> Result<TwinConfig, TwinError> {
        let plant = args.plant_config()?;
        let nvm = args.open_nvm(nvm::DEFAULT_CAPACITY)?;
        let trace = match &args.trace {
            Some(path) => Some(trace::open(path).map_err(|source| TwinError::Trace {
                path: path.display().to_string(),
                source,
            })?),
            None => None,
        };
        Ok(TwinConfig {
            plant,
            nvm,
            sw1: if args.peripheral {
                ButtonState::Pressed
            } else {
                ButtonState::Released
            },
            trace,
        })
    }
}
