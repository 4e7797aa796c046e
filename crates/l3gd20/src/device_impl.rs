//! The methods of [`L3gd20`]: probe, configure, drain the FIFO.

use crate::interface::{I2cInterface, Interface, SlaveAddr, SpiInterface};
use crate::register::{
    CtrlReg1, CtrlReg2, CtrlReg3, CtrlReg4, CtrlReg5, FIFO_DEPTH, FifoCtrlReg, FifoSrcReg, OutTemp,
    OutXL, StatusReg, WhoAmI,
};
use crate::types::{
    Chip, Error, FifoBatch, FifoMode, FifoStatus, Settings, Status, decode_fifo, decode_sample,
    fifo_ctrl,
};

/// The driver. Shadows CTRL_REG1..5 and FIFO_CTRL_REG, which start at their
/// reset values: [`L3gd20::configure`] writes them all, so after a re-probe
/// (for example, after the chip lost power) it brings the chip back.
#[derive(Debug)]
pub struct L3gd20<IFACE> {
    iface: IFACE,
    chip: Option<Chip>,
    settings: Option<Settings>,
    ctrl1: u8,
    ctrl2: u8,
    ctrl3: u8,
    ctrl4: u8,
    ctrl5: u8,
    fifo_ctrl: u8,
}

impl<SPI> L3gd20<SpiInterface<SPI>> {
    pub fn new_with_spi(spi: SPI) -> Self {
        Self::new(SpiInterface::new(spi))
    }
}

impl<SPI> L3gd20<SpiInterface<SPI>> {
    /// Gives the SPI device back.
    pub fn destroy(self) -> SPI {
        self.iface.release()
    }
}

impl<I2C> L3gd20<I2cInterface<I2C>> {
    pub fn new_with_i2c(i2c: I2C, addr: SlaveAddr) -> Self {
        Self::new(I2cInterface::new(i2c, addr))
    }

    /// Gives the I2C bus back.
    pub fn destroy(self) -> I2C {
        self.iface.release()
    }
}

impl<IFACE> L3gd20<IFACE> {
    /// A driver over any [`Interface`].
    pub fn new(iface: IFACE) -> Self {
        L3gd20 {
            iface,
            chip: None,
            settings: None,
            ctrl1: CtrlReg1::RESET,
            ctrl2: CtrlReg2::RESET,
            ctrl3: CtrlReg3::RESET,
            ctrl4: CtrlReg4::RESET,
            ctrl5: CtrlReg5::RESET,
            fifo_ctrl: FifoCtrlReg::RESET,
        }
    }

    /// Gives the interface back.
    pub fn release(self) -> IFACE {
        self.iface
    }

    pub fn interface_mut(&mut self) -> &mut IFACE {
        &mut self.iface
    }

    /// The chip found by the last successful [`L3gd20::probe`].
    pub fn chip(&self) -> Option<Chip> {
        self.chip
    }

    /// The settings of the last successful [`L3gd20::configure`].
    pub fn settings(&self) -> Option<Settings> {
        self.settings
    }

    /// Nominal ODR of the configured rate on the probed chip.
    pub fn odr_hz(&self) -> Option<f64> {
        Some(self.chip?.odr_hz(self.settings?.odr))
    }

    /// The shadowed control registers: CTRL_REG1..5, FIFO_CTRL_REG.
    pub fn shadow(&self) -> [u8; 6] {
        [
            self.ctrl1,
            self.ctrl2,
            self.ctrl3,
            self.ctrl4,
            self.ctrl5,
            self.fifo_ctrl,
        ]
    }
}

impl<IFACE: Interface> L3gd20<IFACE> {
    /// Reads WHO_AM_I and recognises the chip.
    pub fn probe(&mut self) -> Result<Chip, Error<IFACE::Error>> {
        let v = self.iface.read_register(WhoAmI::ADDR)?;
        let chip = Chip::from_who_am_i(v).ok_or(Error::WrongDeviceId(v))?;
        self.chip = Some(chip);
        Ok(chip)
    }

    /// Writes the whole configuration, in this order: CTRL_REG4 (BDU, FS),
    /// CTRL_REG3 (INT2 routing), FIFO_CTRL_REG in bypass (empties the FIFO),
    /// CTRL_REG5 (FIFO_EN), FIFO_CTRL_REG in the chosen mode with the
    /// watermark, and CTRL_REG1 last (ODR, bandwidth, power up, axes on), so
    /// the first sample is taken with everything else already set. The
    /// bypass write is skipped when the chosen mode is bypass.
    pub fn configure(&mut self, s: &Settings) -> Result<(), Error<IFACE::Error>> {
        s.validate().map_err(Error::InvalidSetting)?;
        self.write_ctrl4(s.ctrl_reg4())?;
        self.write_ctrl3(s.ctrl_reg3())?;
        if s.fifo_mode != FifoMode::Bypass {
            self.write_fifo_ctrl(fifo_ctrl(FifoMode::Bypass, s.fifo_watermark))?;
        }
        self.write_ctrl5(s.ctrl_reg5())?;
        self.write_fifo_ctrl(s.fifo_ctrl())?;
        self.write_ctrl1(s.ctrl_reg1())?;
        self.settings = Some(*s);
        Ok(())
    }

    /// Empties the FIFO by passing through bypass mode and returns to the
    /// configured mode.
    pub fn reset_fifo(&mut self) -> Result<(), Error<IFACE::Error>> {
        let keep = self.fifo_ctrl;
        self.write_fifo_ctrl(keep & FifoCtrlReg::WTM_MASK)?;
        self.write_fifo_ctrl(keep)
    }

    /// Reads FIFO_SRC_REG.
    pub fn fifo_status(&mut self) -> Result<FifoStatus, Error<IFACE::Error>> {
        Ok(FifoStatus::from_bits(
            self.iface.read_register(FifoSrcReg::ADDR)?,
        ))
    }

    /// Reads FIFO_SRC_REG, then drains the `level` samples it reports in one
    /// burst read of `6 * level` bytes from OUT_X_L; oldest first in `out`.
    pub fn read_fifo(
        &mut self,
        out: &mut [[i16; 3]; FIFO_DEPTH],
    ) -> Result<FifoBatch, Error<IFACE::Error>> {
        let st = self.fifo_status()?;
        let n = st.level as usize;
        if n == 0 {
            return Ok(FifoBatch {
                count: 0,
                overrun: st.overrun,
            });
        }
        let mut bytes = [0u8; 6 * FIFO_DEPTH];
        self.iface
            .read_registers(OutXL::ADDR, &mut bytes[..6 * n])?;
        let count = decode_fifo(&bytes[..6 * n], n, out);
        Ok(FifoBatch {
            count,
            overrun: st.overrun,
        })
    }

    /// Reads one sample from OUT_X_L..OUT_Z_H (bypass mode: the newest).
    pub fn read_sample(&mut self) -> Result<[i16; 3], Error<IFACE::Error>> {
        let mut b = [0u8; 6];
        self.iface.read_registers(OutXL::ADDR, &mut b)?;
        Ok(decode_sample(&b))
    }

    pub fn read_status(&mut self) -> Result<Status, Error<IFACE::Error>> {
        Ok(Status::from_bits(
            self.iface.read_register(StatusReg::ADDR)?,
        ))
    }

    /// OUT_TEMP: a signed byte, about -1 digit per degC, offset uncalibrated.
    pub fn read_temperature(&mut self) -> Result<i8, Error<IFACE::Error>> {
        Ok(self.iface.read_register(OutTemp::ADDR)? as i8)
    }

    /// Power-down mode (CTRL_REG1.PD = 0); the other bits are kept, so
    /// [`L3gd20::power_up`] restores the configured rate.
    pub fn power_down(&mut self) -> Result<(), Error<IFACE::Error>> {
        self.write_ctrl1(self.ctrl1 & !CtrlReg1::PD)
    }

    pub fn power_up(&mut self) -> Result<(), Error<IFACE::Error>> {
        self.write_ctrl1(self.ctrl1 | CtrlReg1::PD)
    }

    /// Sets the FIFO watermark alone (read-modify-write of the shadow).
    pub fn set_fifo_watermark(&mut self, wtm: u8) -> Result<(), Error<IFACE::Error>> {
        if wtm > 31 {
            return Err(Error::InvalidSetting("fifo watermark must be 0..=31"));
        }
        self.write_fifo_ctrl((self.fifo_ctrl & !FifoCtrlReg::WTM_MASK) | wtm)?;
        if let Some(s) = self.settings.as_mut() {
            s.fifo_watermark = wtm;
        }
        Ok(())
    }

    fn write_ctrl1(&mut self, v: u8) -> Result<(), Error<IFACE::Error>> {
        self.iface.write_register(CtrlReg1::ADDR, v)?;
        self.ctrl1 = v;
        Ok(())
    }

    fn write_ctrl3(&mut self, v: u8) -> Result<(), Error<IFACE::Error>> {
        self.iface.write_register(CtrlReg3::ADDR, v)?;
        self.ctrl3 = v;
        Ok(())
    }

    fn write_ctrl4(&mut self, v: u8) -> Result<(), Error<IFACE::Error>> {
        self.iface.write_register(CtrlReg4::ADDR, v)?;
        self.ctrl4 = v;
        Ok(())
    }

    fn write_ctrl5(&mut self, v: u8) -> Result<(), Error<IFACE::Error>> {
        self.iface.write_register(CtrlReg5::ADDR, v)?;
        self.ctrl5 = v;
        Ok(())
    }

    fn write_fifo_ctrl(&mut self, v: u8) -> Result<(), Error<IFACE::Error>> {
        self.iface.write_register(FifoCtrlReg::ADDR, v)?;
        self.fifo_ctrl = v;
        Ok(())
    }
}
