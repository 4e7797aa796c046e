//! The register map, kept with the datasheet's names (L3GD20 DocID022116,
//! section 7) so the code reads beside it. One type per register: its address
//! as `ADDR`, its reset value as `RESET`, its bits as named constants.
//!
//! The L3GD20H and L3G4200D share this map for everything the driver touches
//! (the L3GD20H adds LOW_ODR at 0x39, which the driver leaves at reset).

/// WHO_AM_I: the device identification, and the values of the parts this
/// driver knows.
pub struct WhoAmI;

impl WhoAmI {
    pub const ADDR: u8 = 0x0F;
    pub const L3GD20: u8 = 0xD4;
    pub const L3GD20H: u8 = 0xD7;
    pub const L3G4200D: u8 = 0xD3;
}

/// REFERENCE: the high-pass filter's reference value (left at reset).
pub struct Reference;

impl Reference {
    pub const ADDR: u8 = 0x25;
}

/// OUT_TEMP: temperature, a signed byte.
pub struct OutTemp;

impl OutTemp {
    pub const ADDR: u8 = 0x26;
}

/// OUT_X_L: the first of the six output bytes (X, Y, Z, little endian by
/// default); burst reads start here.
pub struct OutXL;

impl OutXL {
    pub const ADDR: u8 = 0x28;
}

/// OUT_X_H.
pub struct OutXH;

impl OutXH {
    pub const ADDR: u8 = 0x29;
}

/// OUT_Y_L.
pub struct OutYL;

impl OutYL {
    pub const ADDR: u8 = 0x2A;
}

/// OUT_Y_H.
pub struct OutYH;

impl OutYH {
    pub const ADDR: u8 = 0x2B;
}

/// OUT_Z_L.
pub struct OutZL;

impl OutZL {
    pub const ADDR: u8 = 0x2C;
}

/// OUT_Z_H: the last output byte; with the FIFO on, a burst wraps from here
/// back to OUT_X_L.
pub struct OutZH;

impl OutZH {
    pub const ADDR: u8 = 0x2D;
}

/// CTRL_REG1: DR1 DR0 BW1 BW0 PD Zen Xen Yen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CtrlReg1(pub u8);

impl CtrlReg1 {
    pub const ADDR: u8 = 0x20;
    /// Power-down off, all three axes on (the part leaves reset in power-down).
    pub const RESET: u8 = 0x07;
    pub const DR_SHIFT: u8 = 6;
    pub const BW_SHIFT: u8 = 4;
    /// 1 = normal or sleep mode, 0 = power-down.
    pub const PD: u8 = 1 << 3;
    pub const ZEN: u8 = 1 << 2;
    /// The datasheet puts X at bit 1 and Y at bit 0.
    pub const XEN: u8 = 1 << 1;
    pub const YEN: u8 = 1 << 0;

    pub fn dr(self) -> u8 {
        (self.0 >> Self::DR_SHIFT) & 0b11
    }
    pub fn bw(self) -> u8 {
        (self.0 >> Self::BW_SHIFT) & 0b11
    }
}

/// CTRL_REG2: HPM1 HPM0 (bits 5:4) HPCF3..0 (bits 3:0); high-pass filter
/// configuration. Left at reset: the pipeline wants the DC bias, not to lose it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CtrlReg2(pub u8);

impl CtrlReg2 {
    pub const ADDR: u8 = 0x21;
    pub const RESET: u8 = 0x00;
}

/// CTRL_REG3: I1_Int1 I1_Boot H_Lactive PP_OD I2_DRDY I2_WTM I2_ORun I2_Empty.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CtrlReg3(pub u8);

impl CtrlReg3 {
    pub const ADDR: u8 = 0x22;
    pub const RESET: u8 = 0x00;
    pub const I1_INT1: u8 = 1 << 7;
    pub const I1_BOOT: u8 = 1 << 6;
    /// Interrupt active low on INT1.
    pub const H_LACTIVE: u8 = 1 << 5;
    /// Open drain on the interrupt pins.
    pub const PP_OD: u8 = 1 << 4;
    pub const I2_DRDY: u8 = 1 << 3;
    pub const I2_WTM: u8 = 1 << 2;
    pub const I2_ORUN: u8 = 1 << 1;
    pub const I2_EMPTY: u8 = 1 << 0;
}

/// CTRL_REG4: BDU BLE FS1 FS0 - 0 0 SIM.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CtrlReg4(pub u8);

impl CtrlReg4 {
    pub const ADDR: u8 = 0x23;
    pub const RESET: u8 = 0x00;
    /// Block data update: the output registers are not updated between the
    /// reads of the low and the high byte.
    pub const BDU: u8 = 1 << 7;
    /// Big endian when set; the driver keeps it 0 (little endian).
    pub const BLE: u8 = 1 << 6;
    pub const FS_SHIFT: u8 = 4;
    /// 3-wire SPI when set; the driver keeps 4-wire.
    pub const SIM: u8 = 1 << 0;

    pub fn fs(self) -> u8 {
        (self.0 >> Self::FS_SHIFT) & 0b11
    }
}

/// CTRL_REG5: BOOT FIFO_EN - HPen INT1_Sel1 INT1_Sel0 Out_Sel1 Out_Sel0.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CtrlReg5(pub u8);

impl CtrlReg5 {
    pub const ADDR: u8 = 0x24;
    pub const RESET: u8 = 0x00;
    /// Reboot memory content (reloads the trimming values).
    pub const BOOT: u8 = 1 << 7;
    pub const FIFO_EN: u8 = 1 << 6;
    pub const HPEN: u8 = 1 << 4;
}

/// STATUS_REG: ZYXOR ZOR YOR XOR ZYXDA ZDA YDA XDA.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StatusReg(pub u8);

impl StatusReg {
    pub const ADDR: u8 = 0x27;
    pub const ZYXOR: u8 = 1 << 7;
    pub const ZOR: u8 = 1 << 6;
    pub const YOR: u8 = 1 << 5;
    pub const XOR: u8 = 1 << 4;
    pub const ZYXDA: u8 = 1 << 3;
    pub const ZDA: u8 = 1 << 2;
    pub const YDA: u8 = 1 << 1;
    pub const XDA: u8 = 1 << 0;
}

/// FIFO_CTRL_REG: FM2 FM1 FM0 WTM4..WTM0.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FifoCtrlReg(pub u8);

impl FifoCtrlReg {
    pub const ADDR: u8 = 0x2E;
    pub const RESET: u8 = 0x00;
    pub const FM_SHIFT: u8 = 5;
    pub const WTM_MASK: u8 = 0x1F;
}

/// FIFO_SRC_REG: WTM OVRN EMPTY FSS4..FSS0.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FifoSrcReg(pub u8);

impl FifoSrcReg {
    pub const ADDR: u8 = 0x2F;
    /// FIFO filling is equal to or higher than the watermark level.
    pub const WTM: u8 = 1 << 7;
    /// The FIFO is full (32 samples) and, in stream mode, its oldest sample
    /// is being overwritten.
    pub const OVRN: u8 = 1 << 6;
    pub const EMPTY: u8 = 1 << 5;
    pub const FSS_MASK: u8 = 0x1F;
}

/// The FIFO depth in samples (one sample = X, Y, Z, 6 bytes).
pub const FIFO_DEPTH: usize = 32;
