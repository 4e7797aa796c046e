//! The L3GD20 register map, written from the datasheet (DocID022116, section 7
//! "Register mapping" and section 8 "Register description") and AN4505. The
//! driver has its own copy on purpose: a wrong constant must not be able to
//! hide in both the driver and the device it is tested against.

/// Device identification; read-only.
pub const WHO_AM_I: u8 = 0x0F;
/// PD, axis enables, ODR (DR\[7:6\]) and bandwidth (BW\[5:4\]); reset 0x07.
pub const CTRL_REG1: u8 = 0x20;
/// High-pass filter mode and cut-off; stored only.
pub const CTRL_REG2: u8 = 0x21;
/// Interrupt routing (INT1/INT2 enables); stored only.
pub const CTRL_REG3: u8 = 0x22;
/// BDU (bit 7), BLE (bit 6), FS\[5:4\], SIM (bit 0).
pub const CTRL_REG4: u8 = 0x23;
/// BOOT (bit 7), FIFO_EN (bit 6), HPen, INT1_Sel, Out_Sel.
pub const CTRL_REG5: u8 = 0x24;
/// Reference for the high-pass filter; stored only.
pub const REFERENCE: u8 = 0x25;
/// Temperature, signed byte; read-only.
pub const OUT_TEMP: u8 = 0x26;
/// Data-available and overrun flags; read-only.
pub const STATUS_REG: u8 = 0x27;
pub const OUT_X_L: u8 = 0x28;
pub const OUT_Z_H: u8 = 0x2D;
/// FM\[7:5\] and WTM\[4:0\].
pub const FIFO_CTRL_REG: u8 = 0x2E;
/// WTM (7), OVRN (6), EMPTY (5), FSS\[4:0\]; read-only.
pub const FIFO_SRC_REG: u8 = 0x2F;
/// First of the interrupt-generator registers (INT1_CFG).
pub const INT1_CFG: u8 = 0x30;
/// Interrupt source; read-only (the generator is not emulated, reads 0).
pub const INT1_SRC: u8 = 0x31;
/// Last of the interrupt-generator registers (INT1_DURATION).
pub const INT1_DURATION: u8 = 0x38;

/// Registers are 6-bit addressed (SPI AD\[5:0\]); the map ends at 0x3F.
pub const ADDR_MASK: u8 = 0x3F;

pub mod ctrl1 {
    /// DR\[1:0\], ODR selection.
    pub const DR_SHIFT: u8 = 6;
    /// PD: 0 = power-down, 1 = normal or sleep.
    pub const PD: u8 = 1 << 3;
    pub const ZEN: u8 = 1 << 2;
    pub const YEN: u8 = 1 << 1;
    pub const XEN: u8 = 1 << 0;
    /// Powered down, all three axes enabled.
    pub const RESET: u8 = ZEN | YEN | XEN;
}

pub mod ctrl4 {
    pub const BDU: u8 = 1 << 7;
    /// 0: LSB at the lower address; 1: MSB at the lower address.
    pub const BLE: u8 = 1 << 6;
    pub const FS_SHIFT: u8 = 4;
}

pub mod ctrl5 {
    /// Reboot memory content; self-clearing.
    pub const BOOT: u8 = 1 << 7;
    pub const FIFO_EN: u8 = 1 << 6;
}

pub mod status {
    pub const ZYXOR: u8 = 1 << 7;
    pub const ZOR: u8 = 1 << 6;
    pub const YOR: u8 = 1 << 5;
    pub const XOR: u8 = 1 << 4;
    pub const ZYXDA: u8 = 1 << 3;
    pub const ZDA: u8 = 1 << 2;
    pub const YDA: u8 = 1 << 1;
    pub const XDA: u8 = 1 << 0;
}

pub mod fifo_ctrl {
    pub const FM_SHIFT: u8 = 5;
    pub const WTM_MASK: u8 = 0x1F;
}

pub mod fifo_src {
    pub const WTM: u8 = 1 << 7;
    pub const OVRN: u8 = 1 << 6;
    pub const EMPTY: u8 = 1 << 5;
    pub const FSS_MASK: u8 = 0x1F;
}

/// SPI command byte: bit 7 read, bit 6 auto-increment (MS).
pub mod spi {
    pub const READ: u8 = 1 << 7;
    pub const MS: u8 = 1 << 6;
}

/// I2C sub-address: bit 7 auto-increment.
pub mod i2c {
    pub const AUTO_INC: u8 = 1 << 7;
    /// SDO/SA0 high.
    pub const ADDR_SA0_HIGH: u8 = 0x6B;
    /// SDO/SA0 low.
    pub const ADDR_SA0_LOW: u8 = 0x6A;
}

/// Can the host write this address? Read-only and reserved addresses ignore
/// writes (the datasheet forbids writing reserved registers; we drop them).
pub fn is_writable(addr: u8) -> bool {
    matches!(addr, CTRL_REG1..=REFERENCE | FIFO_CTRL_REG | INT1_CFG)
        || (INT1_SRC + 1..=INT1_DURATION).contains(&addr)
}

/// Reset value of a writable register (all zero except CTRL_REG1).
pub fn reset_value(addr: u8) -> u8 {
    if addr == CTRL_REG1 { ctrl1::RESET } else { 0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_control_reference_fifo_ctrl_and_int1_registers_are_writable() {
        let writable: Vec<u8> = (0..=ADDR_MASK).filter(|&a| is_writable(a)).collect();
        let mut expected: Vec<u8> = (0x20..=0x25).collect();
        expected.push(0x2E);
        expected.push(0x30);
        expected.extend(0x32..=0x38);
        assert_eq!(writable, expected);
    }

    #[test]
    fn ctrl_reg1_resets_to_powered_down_with_all_axes_enabled() {
        assert_eq!(reset_value(CTRL_REG1), 0x07);
        assert_eq!(reset_value(CTRL_REG4), 0x00);
    }
}
